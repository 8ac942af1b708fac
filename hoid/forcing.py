"""Multisine forcing functions: the signal type, a seeded design routine, shipped sets.

A forcing function is a sum of sines at integer harmonics of a base period ``T``
(Paper II Eq. 9, Prelim. Eq. 7.1)::

    f(t) = Σ_k A_k sin(ω_k t + φ_k),    ω_k = 2π n_k / T

Signals are in display units (inch), times in s, frequencies in rad/s.

Public names
------------
Multisine            frozen signal type (harmonics, amplitudes, phases, base_period)
ForcingSet           a named set: target realisations (+ optional disturbance)
load_forcing(name)   shipped set from ``data/forcing/<name>.toml`` or a file path
available_forcing()  names of the shipped sets
crest_factors(...)   crest factors of many phase sets at once (FFT over one period)
choose_harmonics / interleaved_harmonics   log-spaced integer harmonics
choose_phases(...)   the seeded crest-factor phase search
design_multisine(...) -> MultisineDesign;  design_pair(...) -> PairDesign

Crest-factor criterion (``choose_phases``)
------------------------------------------
The thesis only says the phases were "selected to ensure a randomly appearing signal and
to avoid high- and low crest factors" (Paper I Sec. IV-A).  This module makes that
concrete and reproducible:

1. draw ``n_candidates`` phase vectors, i.i.d. uniform on [0, 2π), from
   ``numpy.random.default_rng(seed)``;
2. compute each candidate's crest factor CF = max_t |f(t)| / σ_f over one base period
   (σ_f = sqrt(Σ A_k²/2); the peak from an FFT with at least ``oversample`` = 32 samples
   per period of the highest sine, so it is low by at most 1 − cos(π/32) ≈ 0.5 %);
3. if ``max_crest`` is given (a hard peak bound, e.g. Sheffler et al.'s
   max|f| < 2.6 hm), candidates above it are improved by clipping iterations (clip the
   signal at ``max_crest``·σ, keep the phases of the clipped signal at the harmonics,
   restore the amplitudes) and stop at the first iteration that meets the bound;
4. keep the candidates inside ``crest_band`` (and under ``max_crest``) and return the
   ``n_realisations`` with the smallest |CF − target_crest|.  The default target is
   the median CF of the random candidates — the most typical, randomly appearing value
   — so neither high nor low crest factors are chosen; ties are broken by draw order.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hoid.errors import DataError, ParameterError
from hoid.resources import forcing_dir
from hoid.signals.design import (
    MultisineDesign,
    PairDesign,
    PhaseChoice,
    amplitude_profile,
    choose_harmonics,
    choose_phases,
    design_multisine,
    design_pair,
    interleaved_harmonics,
)
from hoid.signals.multisine import Multisine, crest_factors
from hoid.signals.sets import ForcingSet, forcing_from_mapping
from hoid.tomlfile import read_toml

__all__ = [
    "Multisine",
    "ForcingSet",
    "MultisineDesign",
    "PairDesign",
    "PhaseChoice",
    "load_forcing",
    "available_forcing",
    "plant_input_disturbance",
    "forcing_from_mapping",
    "crest_factors",
    "choose_harmonics",
    "interleaved_harmonics",
    "choose_phases",
    "amplitude_profile",
    "design_multisine",
    "design_pair",
]


def available_forcing() -> tuple[str, ...]:
    """Names of the forcing sets shipped in ``data/forcing/``."""
    return tuple(sorted(p.stem for p in forcing_dir().glob("*.toml")))


def load_forcing(name_or_path: str | Path) -> ForcingSet:
    """Load a shipped forcing set by name (``"vanderel2016"``, ``"bentinck2020"``,
    ``"sheffler2019"``, ``"smoke"``) or from a ``.toml``/``.json`` file path."""
    s = str(name_or_path)
    if isinstance(name_or_path, Path) or s.endswith((".toml", ".json")) or "/" in s or "\\" in s:
        path = Path(name_or_path)
    else:
        path = forcing_dir() / f"{s}.toml"
        if not path.is_file():
            raise DataError(f"unknown forcing set {s!r}; shipped sets: {', '.join(available_forcing())} "
                            "(or give a .toml/.json path)")
    if not path.is_file():
        raise DataError(f"forcing file {path} does not exist")
    try:
        if path.suffix == ".json":
            d = json.loads(path.read_text())
        else:
            d, _ = read_toml(path, what="forcing file")
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: cannot parse: {exc}") from None
    return forcing_from_mapping(d, origin=str(path), name=path.stem)


def plant_input_disturbance(fd: Multisine, plant) -> Multisine:
    """Plant-input disturbance whose open-loop effect at the plant output is ``fd``.

    Experiments often specify the disturbance as its effect at the controlled-element
    output (in inch, like the target) and insert it at the plant input filtered by the
    inverse plant dynamics.  Each sine ``A_k sin(ω_k t + φ_k)`` becomes
    ``A_k/|H_ce(jω_k)| · sin(ω_k t + φ_k − ∠H_ce(jω_k))``, so that
    ``H_ce·f_d,in = fd`` exactly at every ω_k (the inverse is applied per sine, so an
    improper inverse such as s² for a double integrator is no problem).

    Parameters
    ----------
    fd : Multisine
        Output-equivalent disturbance (inch).
    plant : ControlledElement
        The plant ``H_ce``.
    """
    H = plant.freqresp(fd.omega)
    if np.any(H == 0):
        raise ParameterError("the plant has a zero at a disturbance frequency; cannot invert it there")
    return Multisine(fd.harmonics, fd.amplitudes / np.abs(H), fd.phases - np.angle(H), fd.base_period)
