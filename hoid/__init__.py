"""hoid — human-operator identification for manual-control cybernetics.

The science core of the suite: plant and operator models, forcing functions,
simulation (the virtual operator), the frequency-data type, identification methods,
metrics and studies. It imports neither ``experiment`` nor ``analysis`` and never
pygame. Frequencies in rad/s, times in s, signals in display units (inch).

The public names below are importable from ``hoid`` directly (loaded on first use, so
``import hoid`` stays cheap); everything else is reached through its module, and modules
or names that start with ``_`` are internal.

Index
-----
Models (:mod:`hoid.models`)
    ``ControlledElement``, ``gain``, ``single_integrator``, ``double_integrator``,
    ``transfer_function``, ``from_spec``; operator models ``PreviewModel``,
    ``VanDerElModel``, ``model_for_plant``.
Forcing functions (:mod:`hoid.forcing`, :mod:`hoid.signals`)
    ``Multisine``, ``ForcingSet``, ``load_forcing``, ``available_forcing``,
    ``design_multisine``.
The one DFT (:mod:`hoid.frequency.spectral`)
    ``fourier_coefficients``.
Frequency data (:mod:`hoid.frequency.data`, :mod:`hoid.frequency.response`,
:mod:`hoid.frequency.describing`)
    ``FrequencyData``, ``average_runs``, ``read_parquet``; ``FrequencyResponse``
    (a sampled H(jω) with its ``margins()``); ``describing_functions`` (every DF of a
    condition with its spread over runs).
Simulation (:mod:`hoid.simulate`)
    ``simulate_frequency``, ``simulate_time``, ``simulate_runs``, ``StepOperator``.
Protocols (:mod:`hoid.protocol`)
    ``load_protocol``, ``available_protocols``, ``Protocol``.
Identification (:mod:`hoid.identify`, families :mod:`hoid.nm` and :mod:`hoid.ssid`)
    ``get_method``, ``available_methods``, ``IdentificationResult``.
Metrics (:mod:`hoid.metrics`)
    ``mae``, ``vaf``, ``crossover``.
Errors and exit statuses (:mod:`hoid.errors`, :mod:`hoid.exitcodes`)
    ``HoidError``, ``ParameterError``, ``DataError``, ``ProtocolError``, ``ExitCode``.
Studies, sensitivity, reference tables
    :mod:`hoid.studies`, :mod:`hoid.sensitivity`, :mod:`hoid.reference`.
"""

from __future__ import annotations

from hoid._lazy import lazy_names

__version__ = "0.1.0"

_PUBLIC: dict[str, str] = {
    "ControlledElement": "hoid.models.plants",
    "gain": "hoid.models.plants",
    "single_integrator": "hoid.models.plants",
    "double_integrator": "hoid.models.plants",
    "transfer_function": "hoid.models.plants",
    "from_spec": "hoid.models.plants",
    "PreviewModel": "hoid.models.operator",
    "VanDerElModel": "hoid.models.operator",
    "model_for_plant": "hoid.models.operator",
    "Multisine": "hoid.forcing",
    "ForcingSet": "hoid.forcing",
    "load_forcing": "hoid.forcing",
    "available_forcing": "hoid.forcing",
    "design_multisine": "hoid.forcing",
    "fourier_coefficients": "hoid.frequency.spectral",
    "FrequencyData": "hoid.frequency.data",
    "average_runs": "hoid.frequency.data",
    "read_parquet": "hoid.frequency.data",
    "FrequencyResponse": "hoid.frequency.response",
    "describing_functions": "hoid.frequency.describing",
    "simulate_frequency": "hoid.simulate",
    "simulate_time": "hoid.simulate",
    "simulate_runs": "hoid.simulate",
    "StepOperator": "hoid.simulate",
    "load_protocol": "hoid.protocol",
    "available_protocols": "hoid.protocol",
    "Protocol": "hoid.protocol",
    "get_method": "hoid.identify",
    "available_methods": "hoid.identify",
    "IdentificationResult": "hoid.identify",
    "mae": "hoid.metrics",
    "vaf": "hoid.metrics",
    "crossover": "hoid.metrics",
    "HoidError": "hoid.errors",
    "ParameterError": "hoid.errors",
    "DataError": "hoid.errors",
    "ProtocolError": "hoid.errors",
    "ExitCode": "hoid.exitcodes",
}

__all__ = ["__version__", *_PUBLIC]

__getattr__, __dir__ = lazy_names("hoid", globals(), _PUBLIC)
