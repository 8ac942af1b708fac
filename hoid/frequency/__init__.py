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
:mod:`hoid.frequency.describing`
    ``describing_functions``: every DF of a condition as :class:`FrequencyResponse`
    objects, with the one DF-spread definition (Paper II Eqs. 10–11).
:mod:`hoid.frequency.spread`
    The DF-spread formula and its SNR weights ρ (Paper II Eqs. 10–11).
:mod:`hoid.frequency.presence`
    Whether the declared forcing is in a recording (power at the declared harmonics
    against the neighbouring bins), and the best-matching base period and harmonics.
:mod:`hoid.frequency.umethod`
    The U-method terms ``U, F_t, −X`` (Paper II Eq. 8) and the one VAF of a fitted
    model (Eq. 15).

Nothing here imports the method interface (``hoid.identify``), a method family,
``analysis`` or ``experiment`` (``tests/test_structure.py``).
"""
