"""The frequency layer: every frequency-domain quantity the methods and analyses share.

Modules
-------
:mod:`hoid.frequency.spectral`
    The one DFT (``fourier_coefficients``, ``all_coefficients``), per-bin power and the
    remnant power under the forcing sines.
:mod:`hoid.frequency.data`
    :class:`FrequencyData` (Fourier coefficients at ω_t, ω_d, ω_n; Parquet) and the
    phase-corrected run average of Paper II Sec. IV-B5.
:mod:`hoid.frequency.response`
    :class:`FrequencyResponse`, the stored type of a sampled response ``H(jω)``.
:mod:`hoid.frequency.multiloop`
    Open-loop subsystem DFs by the multi-loop Fourier-coefficient method
    (Prelim. Eqs. 2.1–2.4).

Nothing here imports an identification method family, ``analysis`` or ``experiment``.
"""
