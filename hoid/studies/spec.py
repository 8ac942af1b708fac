"""Study definitions: cells, method variants, tasks and their seeds.

A *study* is a grid of *cells* (plant × noise ratio) with a number of *realisations*
per cell (Paper I Sec. IV-E, Paper II Sec. IV-B5: 40, or 1 for noiseless data) and a
list of *method variants* (a label, a registered method name and its options, e.g.
``SSID_d05 = SSID(density=5)``).  One realisation is the phase-corrected average of one
simulated run per target realisation (:func:`hoid.simulate.simulate_runs`).

Every realisation of a cell is simulated twice: once with the target only (data kind
``"t"``, consumed by the single-forcing methods SSID, CLDF_t, U1_t, U1_n) and once with
target and disturbance (``"td"``, consumed by CLDF_td, OLDF, U2_td, U2_n and by the DF
spread of Paper II Sec. V-A, which "takes the runs with two forcing functions").  All
methods of the same data kind fit the *same* simulated data.

Seeds (documented contract)
---------------------------
``numpy.random.SeedSequence(study_seed, spawn_key=(crc32(cell_id), realisation, s))``
with ``s = crc32("data:" + kind)`` for the simulation of a realisation and
``s = crc32("fit:" + method_label)`` for the random multi-start of a method.  The
first 62 bits of ``generate_state(1, uint64)`` are the integer seed.  CRC-32 of the
UTF-8 names keeps seeds independent of the order in which cells and methods are listed
and stable across Python processes (no ``hash()`` randomisation).  Two tasks that
differ only in their realisation therefore get different seeds, and the task key (see
:attr:`Task.key`) contains study, cell, method, realisation and seed, so re-running
identical calls is never deduplicated and a resume skips exactly the finished tasks.
"""

from __future__ import annotations

import hashlib
import json
import zlib
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from hoid.errors import ParameterError, check_option
from hoid.identify.bounds import MAX_POOL_DENSITY
from hoid.identify.rows import U_METHODS, U_WEIGHTS
from hoid.models.plants import PLANT_GAIN
from hoid.studies.cells import Cell, protocol_cells, reference_cells

__all__ = [
    "NOISE_RATIOS",
    "PAPER1_DENSITIES",
    "PAPER1_DEFAULT_DENSITIES",
    "PAPER2_SSID_DENSITY",
    "PAPER2_METHODS",
    "UMETHODS",
    "U_WEIGHTS",
    "Cell",
    "MethodVariant",
    "Task",
    "StudySpec",
    "derive_seed",
    "data_kind_for",
    "build_study",
    "STUDIES",
    "DISTURBANCE_SCALINGS",
    "REMNANT_MODES",
    "DEFAULT_PROTOCOL",
    "INTERPOLATIONS",
    "PAPER1_NARROW_AFTER",
    "paper1_di_window",
    "FOLD_FITS",
]

NOISE_RATIOS: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75)
PAPER1_DENSITIES: tuple[int, ...] = (1, 2, 3, 4, 5, 7, 10, 12)
#: paper1 default: every density of Paper I Sec. IV-E (Figs. 5-7), the full pool (12) included
PAPER1_DEFAULT_DENSITIES: tuple[int, ...] = PAPER1_DENSITIES
#: paper2 SSID pool density: 12 is the Paper II Table III pool, as the thesis ran it
PAPER2_SSID_DENSITY = 12
PAPER2_METHODS: tuple[str, ...] = ("SSID", "CLDF_t", "CLDF_td", "OLDF", "U1_t", "U2_td")
UMETHODS: tuple[str, ...] = ("U1_t", "U1_n", "U2_td", "U2_n")
#: the DF-spread pseudo method (Paper II Eqs. 10-11), one row per realisation
DF_SPREAD = "DF_spread"
STUDIES: tuple[str, ...] = ("paper2", "paper1", "umethods")
DISTURBANCE_SCALINGS: tuple[str, ...] = ("plant_input", "output_equivalent")
REMNANT_MODES: tuple[str, ...] = ("noise_ratio", "fixed_gain", "shared_gain")
#: the experiment whose settings the studies take by default (protocols/bentinck2020.toml:
#: forcing set, output-equivalent disturbance, timing, plant gains, remnant lag)
DEFAULT_PROTOCOL = "bentinck2020"
#: OLDF / DF-spread coefficient interpolation (:func:`hoid.frequency.multiloop.multiloop_fc`)
INTERPOLATIONS: tuple[str, ...] = ("linear", "polar")
#: Paper I Sec. V-B: "for DI dynamics ... the limits for K_e and tau_f are adjusted
#: after d_CP = 5" (to cut the computation time; the lower-density optima did not lie in
#: the parts left out).  The new limits appear only in the (missing) Figs. 7-8.
PAPER1_NARROW_AFTER = 5
#: Fits that get leave-one-run-out refits for the verdict (:func:`hoid.identify.verdict.assess`):
#: ``local`` those whose fold fits are a local search from the estimate (Nelder–Mead:
#: 5 starts per fold, ~1/4 of the fit's time), ``all`` also SSID (each fold repeats the
#: pool search: 5x the fit's time), ``none`` no folds (no jackknife, no validation VAF).
FOLD_FITS: tuple[str, ...] = ("local", "all", "none")


def paper1_di_window() -> dict[str, tuple[float, float]]:
    """The DI K_e and τ_f window of ``paper1`` above d_CP = :data:`PAPER1_NARROW_AFTER`.

    Paper I Sec. V-B narrows these two limits for DI after d_CP = 5 but prints the new
    limits only in its Figs. 7-8, which the text lacks.  This suite takes the DI ranges
    of the earlier experiments' fits that the pool limits were chosen from (App. Table
    1.1, combined DI column: K_e* 0.12-0.51, τ_f 0.37-1.93 s; ``app_table1_3`` in
    ``data/reference``).  The grid of each density is kept (its step stays that of the
    Paper I Eq. 21 grid over the full limits); only the entries outside the window are
    left out, so the pool shrinks and a lower-density optimum inside the window stays
    reachable.
    """
    from hoid.reference import limits

    lim = limits("app_table1_3", "combined_DI")
    return {k: (float(lim[k][0]), float(lim[k][1])) for k in ("K_e", "tau_f")}


def _crc(text: str) -> int:
    return zlib.crc32(text.encode("utf-8")) & 0xFFFFFFFF


def derive_seed(study_seed: int, cell_id: str, realisation: int, stream: str) -> int:
    """Integer seed of one task (see the module docstring for the rule)."""
    ss = np.random.SeedSequence(int(study_seed), spawn_key=(_crc(cell_id), int(realisation), _crc(stream)))
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(2))


def data_kind_for(method: str) -> str:
    """``"t"`` for methods that use the target forcing only (Paper II Table I, App. Table
    8.1: they get target-only data), ``"td"`` for the others and the DF spread."""
    if method == DF_SPREAD:
        return "td"
    from hoid.identify.registry import get_method

    return get_method(method).data_kind


@dataclass(frozen=True)
class MethodVariant:
    """A labelled method with options, e.g. ``MethodVariant("SSID_d05", "SSID", {"density": 5})``."""

    label: str
    method: str
    options: Mapping[str, Any] = field(default_factory=dict)

    @property
    def data_kind(self) -> str:
        return data_kind_for(self.method)

    def to_dict(self) -> dict[str, Any]:
        return {"label": self.label, "method": self.method, "options": dict(self.options)}


@dataclass(frozen=True)
class Task:
    """One unit of work: a method variant on one realisation of one cell."""

    study: str
    cell: Cell
    variant: MethodVariant
    realisation: int
    seed: int          # multi-start seed of the method (or the DF-spread task's own seed)
    data_seed: int     # seed of the simulated realisation it consumes

    @property
    def key(self) -> str:
        """Unique, file-name safe key: study, cell, method, realisation and seed."""
        return f"{self.study}__{self.cell.id}__{self.variant.label}__r{self.realisation:03d}__s{self.seed}"

    @property
    def data_key(self) -> tuple[str, int, str]:
        return (self.cell.id, self.realisation, self.variant.data_kind)


@dataclass(frozen=True)
class StudySpec:
    """A whole study (all that determines its results; hashed into the manifest)."""

    name: str
    cells: tuple[Cell, ...]
    variants: tuple[MethodVariant, ...]
    realisations: int            # per noisy cell; noiseless cells get 1
    seed: int = 2020
    forcing: str = "bentinck2020"
    n_targets: int = 5           # target realisations (runs) per realisation
    fs: float = 100.0            # Hz
    run_in: float = 8.0          # s
    df_spread: bool = False      # add the DF-spread rows (Paper II Sec. V-A)
    quick: bool = False
    #: what the forcing set's disturbance means (hoid.protocol): "plant_input" (added at
    #: the plant input as it is) or "output_equivalent" (its open-loop effect at the
    #: plant output; the plant input gets the inverse-plant-filtered signal)
    disturbance_scaling: str = "plant_input"
    #: remnant level: "noise_ratio" (K_r tuned per run to the cell's noise ratio),
    #: "fixed_gain" (one expected K_r per cell and data kind: the noise ratio scatters),
    #: "shared_gain" (one K_r per cell, that of the target-only data, for both kinds)
    remnant: str = "noise_ratio"
    protocol: str = ""           # protocol the cells came from ("" = reference tables)
    protocol_hash: str = ""      # its content hash (SHA-256)
    #: OLDF's and the DF spread's coefficient interpolation (:data:`INTERPOLATIONS`) and
    #: whether the coefficients are divided by their own forcing coefficient before it
    #: (True, the default) or interpolated raw as Prelim. Eqs. 2.1-2.4 print them
    interpolation: str = "linear"
    normalise: bool = True
    #: the U methods' row weights: "uniform" (Paper II Eq. 8 as printed) or "sml" (each
    #: residual divided by its run-to-run standard deviation, :mod:`hoid.identify.rows`)
    u_weights: str = "uniform"
    #: which fits get their leave-one-run-out refits (:data:`FOLD_FITS`) and their starts
    fold_fits: str = "local"
    fold_starts: int = 5

    def n_realisations(self, cell: Cell) -> int:
        return 1 if cell.noise_ratio == 0 else int(self.realisations)

    def tasks(self) -> list[Task]:
        """All tasks, in a stable order (cells, realisations, variants)."""
        out: list[Task] = []
        variants = list(self.variants)
        if self.df_spread:
            variants.append(MethodVariant(DF_SPREAD, DF_SPREAD))
        for cell in self.cells:
            for r in range(1, self.n_realisations(cell) + 1):
                for v in variants:
                    ds = derive_seed(self.seed, cell.id, r, "data:" + v.data_kind)
                    s = derive_seed(self.seed, cell.id, r, "fit:" + v.label)
                    out.append(Task(self.name, cell, v, r, s, ds))
        return out

    def to_dict(self) -> dict[str, Any]:
        d = {"name": self.name, "cells": [c.to_dict() for c in self.cells],
             "variants": [v.to_dict() for v in self.variants], "realisations": self.realisations,
             "seed": self.seed, "forcing": self.forcing, "n_targets": self.n_targets, "fs": self.fs,
             "run_in": self.run_in, "df_spread": self.df_spread, "quick": self.quick}
        # every setting that moves a row; rows carry a verdict, so its fold settings and
        # thresholds belong here too (folders made before verdicts were recorded are
        # reported with --report-only, not resumed)
        from hoid.identify.verdict import DEFAULT_THRESHOLDS

        d.update({k: getattr(self, k) for k in ("disturbance_scaling", "remnant", "protocol",
                                                "protocol_hash", "interpolation", "normalise")})
        if self.u_weights != "uniform":  # absent at the default: folders made before it resume
            d["u_weights"] = self.u_weights
        d["verdict"] = {"fold_fits": self.fold_fits, "fold_starts": int(self.fold_starts),
                        **DEFAULT_THRESHOLDS.to_dict()}
        return d

    def folds_for(self, method) -> bool:
        """Whether fits of ``method`` (a registered Method) get fold fits (:attr:`fold_fits`)."""
        local = method.accepts("x0") and method.accepts("bounds")  # NM folds start at the estimate
        return self.fold_fits == "all" or (self.fold_fits == "local" and local)

    def fingerprint(self) -> str:
        """SHA-256 of the canonical JSON of :meth:`to_dict` without ``realisations``
        (guards resume against changed settings).

        The number of realisations is left out on purpose: task keys and seeds do not
        depend on it, so a study can be extended (10 -> 40 realisations) in place and
        the finished realisations are reused.
        """
        d = self.to_dict()
        d.pop("realisations")
        blob = json.dumps(d, sort_keys=True, default=float).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


# ---------------------------------------------------------------------------- builders
def build_study(name: str, *, quick: bool = False, seed: int = 2020, realisations: int | None = None,
                plants: Sequence[str] | None = None, noise_ratios: Sequence[float] | None = None,
                methods: Sequence[str] | None = None, densities: Sequence[int] | None = None,
                ssid_density: int = PAPER2_SSID_DENSITY, ssid_options: Mapping[str, Any] | None = None,
                nm_options: Mapping[str, Any] | None = None, di_gain: float | None = None,
                n_targets: int | None = None, polish: bool = False,
                protocol: str | None = DEFAULT_PROTOCOL,
                forcing: str | None = None, disturbance_scaling: str | None = None,
                remnant: str = "noise_ratio", interpolation: str = "linear", normalise: bool = True,
                di_limits: str = "narrowed", fold_fits: str = "local",
                fold_starts: int | None = None, u_weights: str = "uniform") -> StudySpec:
    """The specification of ``paper2``, ``paper1`` or ``umethods``.

    Parameters
    ----------
    name : {"paper2", "paper1", "umethods"}
    quick : bool
        Small version for tests and CI: NR 0 and 0.5, 2 realisations, 2 target
        realisations per realisation, 20 NM starts, SSID density 1, densities (1, 2).
    seed : int
        Study seed (see :func:`derive_seed`).
    realisations : int, optional
        Realisations per noisy cell (default 40, quick 2).
    plants, noise_ratios : optional
        Subsets of ("SI", "DI") and of :data:`NOISE_RATIOS`.
    methods : optional
        Registered method names (paper2 default :data:`PAPER2_METHODS`, umethods
        :data:`UMETHODS`; paper1 is SSID only).
    densities : optional
        paper1: candidate-pool densities d_CP (default :data:`PAPER1_DEFAULT_DENSITIES`,
        the thesis' 1, 2, 3, 4, 5, 7, 10 and 12).
    ssid_density : int
        paper2: d_CP of SSID (Paper I Eq. 20); default 12, the full Paper II Table III
        pool of the thesis.
    polish : bool
        Add a polished variant ``<method>_polish`` of every Nelder–Mead method beside the
        thesis' un-polished one (both reported).
    ssid_options, nm_options : mapping, optional
        Extra options passed to SSID / to the Nelder-Mead methods.
    di_gain : float, optional
        Gain K of the DI plant K/s^2: default the protocol's, else
        :data:`hoid.models.plants.PLANT_GAIN` (5; the papers print 1.5, see data/README.md,
        "Known inconsistencies").  Given, it overrides the protocol, 5 included.
    n_targets : int, optional
        Target realisations (runs) per realisation, default 5 (quick 2).
    protocol : str, optional
        An experiment protocol (name or path, :func:`hoid.protocol.load_protocol`);
        default :data:`DEFAULT_PROTOCOL`, the experiment of the thesis.  The cells take
        plant gains, preview time, operator parameters and remnant lag from its
        target-and-disturbance condition of each plant, the study its forcing set,
        disturbance scaling (``output_equivalent`` in bentinck2020), sample rate and
        run-in.  ``paper1`` keeps the operator parameters of Paper I Table III (they
        differ from the protocol's Paper II Table II only in the DI τ_f, 0.95 s against
        1.05 s).  ``forcing``, ``disturbance_scaling`` and ``di_gain``, when given,
        override it; every setting is in the fingerprint and in each result row.
        ``None``, ``""`` or ``"none"``: no protocol, the reference tables with the
        forcing set bentinck2020 and the disturbance added at the plant input.
    forcing, disturbance_scaling : str, optional
        Forcing set (shipped name) and disturbance reading (:data:`DISTURBANCE_SCALINGS`);
        default the protocol's.  ``disturbance_scaling="plant_input"`` is the
        sensitivity case (the multisine added at the plant input as it is).
    remnant : {"noise_ratio", "fixed_gain", "shared_gain"}
        Remnant level (see :class:`StudySpec`).
    interpolation : {"linear", "polar"}
        OLDF's and the DF spread's interpolation of the other forcing set's coefficients
        (:func:`hoid.frequency.multiloop.multiloop_fc`).
    normalise : bool
        True (default): the coefficients are divided by their own forcing coefficient
        before they are interpolated (smooth ratios instead of coefficients that carry
        each sine's random phase); False: the raw coefficients, as Prelim. Eqs. 2.1-2.4
        print them.
    di_limits : {"narrowed", "full"}
        paper1: "narrowed" (default) leaves the DI pool entries outside
        :func:`paper1_di_window` out above d_CP = :data:`PAPER1_NARROW_AFTER`, as Paper I
        Sec. V-B does; "full" searches the whole Paper I Table IV limits at every density.
    fold_fits : {"local", "all", "none"}
        Which fits get their leave-one-run-out refits for the verdict (:data:`FOLD_FITS`).
    fold_starts : int, optional
        Starts of a Nelder–Mead fold fit (default
        :data:`hoid.identify.resampling.FOLD_STARTS`, as the subject analysis).
    u_weights : {"uniform", "sml"}
        Row weights of the U methods (:data:`U_WEIGHTS`): "uniform" is Paper II Eq. 8 as
        printed; "sml" divides each residual by its run-to-run standard deviation, which
        removes the bias of X's remnant (:mod:`hoid.identify.cost`).
    """
    check_option("study", name, STUDIES)
    check_option("remnant", remnant, REMNANT_MODES)
    check_option("interpolation", interpolation, INTERPOLATIONS)
    check_option("di_limits", di_limits, ("narrowed", "full"))
    check_option("fold_fits", fold_fits, FOLD_FITS)
    check_option("u_weights", u_weights, U_WEIGHTS)
    from hoid.identify.resampling import FOLD_STARTS

    fold_starts = FOLD_STARTS if fold_starts is None else fold_starts
    if isinstance(fold_starts, bool) or int(fold_starts) != fold_starts or fold_starts < 1:
        raise ParameterError(f"fold_starts={fold_starts!r} must be an integer >= 1")
    if protocol is not None and str(protocol).strip().lower() in ("", "none"):
        protocol = None
    if disturbance_scaling is not None:
        check_option("disturbance_scaling", disturbance_scaling, DISTURBANCE_SCALINGS)
    gains = dict(PLANT_GAIN, DI=PLANT_GAIN["DI"] if di_gain is None else float(di_gain))
    if not gains["DI"] > 0:
        raise ParameterError(f"di_gain={di_gain!r} must be > 0")
    plants = tuple(plants or ("SI", "DI"))
    for p in plants:
        check_option("plant", p, ("SI", "DI"))
    ratios = tuple(noise_ratios) if noise_ratios is not None else ((0.0, 0.5) if quick else NOISE_RATIOS)
    if realisations is None:
        realisations = 2 if quick else 40
    if int(realisations) < 1:
        raise ParameterError(f"realisations={realisations!r} must be >= 1")
    if n_targets is None:
        n_targets = 2 if quick else 5
    nm = dict({"starts": 20} if quick else {}, **(nm_options or {}))
    # one thread per Dask worker: SSID's own numba parallelism off, no nested progress bars
    ssid = dict({"parallel": False, "progress": False}, **(ssid_options or {}))
    if name == "paper1":
        dens = tuple(densities) if densities is not None else ((1, 2) if quick else PAPER1_DEFAULT_DENSITIES)
        for d in dens:
            if isinstance(d, bool) or int(d) != d or not 1 <= d <= MAX_POOL_DENSITY:
                raise ParameterError(f"density d_CP={d!r} is not allowed; allowed: an integer "
                                     f"from 1 to {MAX_POOL_DENSITY}")
        window = {"DI": {k: list(v) for k, v in paper1_di_window().items()}}

        def p1_options(d: int) -> dict[str, Any]:
            o = dict(ssid, density=int(d))
            if di_limits == "narrowed" and int(d) > PAPER1_NARROW_AFTER:
                o["pool_window"] = window  # applies to DI data only (keyed by plant kind)
            return o

        variants = tuple(MethodVariant(f"SSID_d{int(d):02d}", "SSID", p1_options(d)) for d in dens)
        table, df = "paper1_table3", False
    else:
        names = tuple(methods) if methods is not None else (PAPER2_METHODS if name == "paper2" else UMETHODS)
        from hoid.identify.registry import get_method

        def options(m: str) -> dict[str, Any]:  # by family: SSID's pool, the NM starts
            meth = get_method(m)
            if meth.family == "ssid":
                return dict(ssid, density=int(1 if quick else ssid_density))
            o = dict(nm)
            if meth.accepts("interpolation"):  # used by OLDF: the multi-loop FC describing functions
                o["interpolation"] = interpolation
                if not normalise:
                    o["normalise"] = False
            if m in U_METHODS and u_weights != "uniform":
                o["weights"] = u_weights
            return o

        variants = tuple(MethodVariant(m, m, options(m)) for m in names)
        if polish:
            variants = variants + tuple(MethodVariant(f"{v.label}_polish", v.method, dict(v.options, polish=True))
                                        for v in variants if get_method(v.method).accepts("polish"))
        table, df = "paper2_table2", name == "paper2"
    labels = [v.label for v in variants]
    if len(set(labels)) != len(labels):
        raise ParameterError(f"methods {labels} contain duplicates")
    setup: dict[str, Any] = {"forcing": "bentinck2020", "disturbance_scaling": "plant_input"}
    if protocol:
        cells, setup = protocol_cells(protocol, plants, ratios, None if di_gain is None else gains["DI"],
                                       params_table=table if name == "paper1" else None)
    else:
        cells = reference_cells(table, plants, ratios, gains)
    if forcing is not None:
        setup["forcing"] = str(forcing)
    if disturbance_scaling is not None:
        setup["disturbance_scaling"] = disturbance_scaling
    return StudySpec(name=name, cells=cells, variants=variants,
                     realisations=int(realisations), seed=int(seed), n_targets=int(n_targets),
                     df_spread=df, quick=bool(quick), remnant=remnant,
                     interpolation=interpolation, normalise=bool(normalise), fold_fits=fold_fits,
                     fold_starts=int(fold_starts), u_weights=u_weights, **setup)
