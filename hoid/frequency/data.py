"""The frequency-data type that identification consumes.

A :class:`FrequencyData` holds the Fourier coefficients (convention of
:mod:`hoid.frequency.spectral`) of the signals ``f_t, f_d, u, x, e`` at three disjoint sets of
harmonics of the base period ``T``:

* ``"t"`` — the target frequencies ω_t,
* ``"d"`` — the disturbance frequencies ω_d (empty without disturbance),
* ``"n"`` — the remnant frequencies ω_n (all other harmonics up to a limit).

It also records how many runs were averaged, the plant, the preview time and, when
available, the per-run coefficients (for the DF spread of Paper II Eqs. 10–11).  The
simulations of :mod:`hoid.simulate` produce it, and ``analysis`` produces it from run
files; it is written to and read from Parquet.

Averaging (Paper II Sec. IV-B5): :func:`average_runs` rotates each run's coefficients
at ω_t by the run's target phase (so that every run's F_t equals ``A_k·e^{−jπ/2}``,
the phase-zero sine) and then averages.  At ω_d and ω_n nothing is rotated: the
disturbance realisation is the same in every run and the remnant is incoherent anyway.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from hoid.errors import DataError, check_option
from hoid.models.plants import ControlledElement
from hoid.frequency.spectral import all_coefficients, highest_harmonic

__all__ = ["SIGNALS", "SETS", "FrequencyData", "average_runs", "from_time_signals", "read_parquet"]

SIGNALS: tuple[str, ...] = ("f_t", "f_d", "u", "x", "e")
SETS: tuple[str, ...] = ("t", "d", "n")
_META_KEY = b"hoid.frequency_data"
_FORMAT_VERSION = 1


def _as_complex(a, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=complex)
    if not np.all(np.isfinite(arr)):
        raise DataError(f"frequency data: {name} contains NaN or infinite values")
    return arr


@dataclass(frozen=True)
class FrequencyData:
    """Fourier coefficients at the forcing and remnant frequencies.

    Parameters
    ----------
    k : mapping set → int array
        Harmonic indices for the sets ``"t"``, ``"d"``, ``"n"`` (missing sets are empty).
    coefs : mapping set → mapping signal → complex array
        Coefficients of each signal at each set; shape ``(len(k[set]),)``.
    base_period : float
        Base period T (s); ``ω = 2π k/T``.
    plant : ControlledElement
    preview_time : float
        Preview time τ_p (s) of the display.
    n_runs : int
        Number of runs averaged.
    per_run : mapping, optional
        Like ``coefs`` with a leading run axis ``(n_runs, len(k[set]))``.
    meta : mapping
        Free JSON-able provenance (subject, condition, source files, ...).
    """

    k: Mapping[str, np.ndarray]
    coefs: Mapping[str, Mapping[str, np.ndarray]]
    base_period: float
    plant: ControlledElement
    preview_time: float = 0.0
    n_runs: int = 1
    per_run: Mapping[str, Mapping[str, np.ndarray]] | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (self.base_period > 0 and np.isfinite(self.base_period)):
            raise DataError(f"frequency data: base_period={self.base_period!r} s must be > 0")
        if int(self.n_runs) < 1:
            raise DataError(f"frequency data: n_runs={self.n_runs!r} must be >= 1")
        k = {s: np.asarray(self.k.get(s, ()), dtype=np.int64).reshape(-1) for s in SETS}
        unknown = set(self.k) - set(SETS)
        if unknown:
            raise DataError(f"frequency data: unknown frequency sets {sorted(unknown)}; allowed {SETS}")
        allk = np.concatenate([k[s] for s in SETS])
        if allk.size and allk.min() <= 0:
            raise DataError("frequency data: harmonic indices must be positive")
        if len(np.unique(allk)) != len(allk):
            raise DataError("frequency data: the target, disturbance and remnant harmonics overlap")
        coefs: dict[str, dict[str, np.ndarray]] = {}
        for s in SETS:
            given = self.coefs.get(s, {})
            coefs[s] = {}
            for sig in SIGNALS:
                if sig in given:
                    arr = _as_complex(given[sig], f"{sig} at set {s!r}").reshape(-1)
                elif len(k[s]) == 0:
                    arr = np.zeros(0, complex)
                else:
                    raise DataError(f"frequency data: missing coefficients of {sig!r} at set {s!r}")
                if arr.shape != k[s].shape:
                    raise DataError(f"frequency data: {sig} at set {s!r} has {arr.size} values "
                                    f"but there are {k[s].size} harmonics")
                coefs[s][sig] = arr
        per_run = None
        if self.per_run is not None:
            per_run = {}
            for s in SETS:
                per_run[s] = {}
                for sig in SIGNALS:
                    arr = _as_complex(self.per_run.get(s, {}).get(sig, np.zeros((self.n_runs, 0))),
                                      f"per-run {sig} at set {s!r}")
                    if arr.shape != (int(self.n_runs), k[s].size):
                        raise DataError(f"frequency data: per-run {sig} at set {s!r} has shape "
                                        f"{arr.shape}, expected {(int(self.n_runs), k[s].size)}")
                    per_run[s][sig] = arr
        object.__setattr__(self, "k", k)
        object.__setattr__(self, "coefs", coefs)
        object.__setattr__(self, "per_run", per_run)
        object.__setattr__(self, "n_runs", int(self.n_runs))
        object.__setattr__(self, "base_period", float(self.base_period))
        object.__setattr__(self, "preview_time", float(self.preview_time))
        object.__setattr__(self, "meta", dict(self.meta))

    # ------------------------------------------------------------------ access
    def omega(self, which: str) -> np.ndarray:
        """Frequencies (rad/s) of set ``which`` ("t", "d" or "n")."""
        return 2.0 * np.pi * self.k[which] / self.base_period

    @property
    def omega_t(self) -> np.ndarray:
        return self.omega("t")

    @property
    def omega_d(self) -> np.ndarray:
        return self.omega("d")

    @property
    def omega_n(self) -> np.ndarray:
        return self.omega("n")

    def coef(self, signal: str, which: str, *, run: int | None = None) -> np.ndarray:
        """Coefficients of ``signal`` at set ``which``; ``run`` selects one run."""
        check_option("signal", signal, SIGNALS)
        check_option("frequency set", which, SETS)
        if run is None:
            return self.coefs[which][signal]
        if self.per_run is None:
            raise DataError("this frequency data holds no per-run coefficients")
        return self.per_run[which][signal][run]

    def need_runs(self, n: int, what: str) -> None:
        """Raise :class:`~hoid.errors.DataError` naming ``what`` unless the data hold the
        per-run coefficients of at least ``n`` runs (the resampling, the bootstrap and the
        run-to-run noise model all start from them)."""
        if self.per_run is None or self.n_runs < n:
            have = " without per-run coefficients" if self.per_run is None else ""
            raise DataError(f"{what} needs the per-run coefficients of >= {n} runs; these data hold "
                            f"{self.n_runs} run(s){have}")

    @property
    def has_disturbance(self) -> bool:
        """True when the disturbance has power at ω_d."""
        return self.k["d"].size > 0 and bool(np.any(np.abs(self.coefs["d"]["f_d"]) > 0))

    @property
    def H_cl_t(self) -> np.ndarray:
        """Closed-loop target DF ``X/F_t`` at ω_t."""
        return self.coefs["t"]["x"] / self.coefs["t"]["f_t"]

    @property
    def H_cl_d(self) -> np.ndarray:
        """Closed-loop disturbance DF ``X/F_d`` at ω_d."""
        if not self.has_disturbance:
            raise DataError("this frequency data has no disturbance (no power at ω_d)")
        return self.coefs["d"]["x"] / self.coefs["d"]["f_d"]

    def with_meta(self, **meta: Any) -> "FrequencyData":
        """A copy with extra metadata."""
        return replace(self, meta={**self.meta, **meta})

    def remnant_limited(self, omega_max: float) -> "FrequencyData":
        """A copy whose remnant set keeps only ω_n ≤ ``omega_max`` (rad/s)."""
        keep = self.omega_n <= omega_max
        k = dict(self.k)
        k["n"] = self.k["n"][keep]
        coefs = {s: dict(v) for s, v in self.coefs.items()}
        coefs["n"] = {sig: a[keep] for sig, a in self.coefs["n"].items()}
        per_run = None
        if self.per_run is not None:
            per_run = {s: dict(v) for s, v in self.per_run.items()}
            per_run["n"] = {sig: a[:, keep] for sig, a in self.per_run["n"].items()}
        return replace(self, k=k, coefs=coefs, per_run=per_run)

    # ------------------------------------------------------------------ Parquet
    def to_frame(self):
        """Long table: one row per (run, set, harmonic); run = −1 is the average."""
        import pandas as pd

        rows: dict[str, list] = {"run": [], "set": [], "k": [], "omega": []}
        for sig in SIGNALS:
            rows[f"{sig}_re"] = []
            rows[f"{sig}_im"] = []

        def add(run: int, s: str, values: Mapping[str, np.ndarray]) -> None:
            n = self.k[s].size
            rows["run"].extend([run] * n)
            rows["set"].extend([s] * n)
            rows["k"].extend(self.k[s].tolist())
            rows["omega"].extend(self.omega(s).tolist())
            for sig in SIGNALS:
                rows[f"{sig}_re"].extend(values[sig].real.tolist())
                rows[f"{sig}_im"].extend(values[sig].imag.tolist())

        for s in SETS:
            add(-1, s, self.coefs[s])
        if self.per_run is not None:
            for r in range(self.n_runs):
                for s in SETS:
                    add(r, s, {sig: self.per_run[s][sig][r] for sig in SIGNALS})
        df = pd.DataFrame(rows)
        return df.astype({"run": "int32", "k": "int64"})

    def to_parquet(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write to Parquet atomically (temp file, fsync, rename); never overwrites by default."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        from hoid.atomic import atomic_file

        path = Path(path)
        table = pa.Table.from_pandas(self.to_frame(), preserve_index=False)
        meta = {
            "version": _FORMAT_VERSION,
            "base_period": self.base_period,
            "n_runs": self.n_runs,
            "plant": self.plant.to_dict(),
            "preview_time": self.preview_time,
            "has_per_run": self.per_run is not None,
            "meta": self.meta,
        }
        table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                               _META_KEY: json.dumps(meta).encode()})
        with atomic_file(path, overwrite=overwrite) as fh:
            pq.write_table(table, fh)
        return path


def read_parquet(path: str | Path) -> FrequencyData:
    """Read frequency data from Parquet; errors name the file and the fault."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.exists():
        raise DataError(f"{path}: no such frequency-data file")
    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise DataError(f"{path}: not a readable Parquet file ({exc})") from None
    raw = (table.schema.metadata or {}).get(_META_KEY)
    if raw is None:
        raise DataError(f"{path}: not a frequency-data file (schema metadata "
                        f"{_META_KEY.decode()!r} missing)")
    try:
        meta = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise DataError(f"{path}: frequency-data metadata is not valid JSON ({exc}); "
                        "allowed: one JSON object") from None
    if not isinstance(meta, dict):
        raise DataError(f"{path}: frequency-data metadata is a JSON {type(meta).__name__}; "
                        "allowed: one JSON object")
    need = ["run", "set", "k"] + [f"{s}_{p}" for s in SIGNALS for p in ("re", "im")]
    missing = [c for c in need if c not in table.column_names]
    if missing:
        raise DataError(f"{path}: missing columns {', '.join(missing)}")
    df = table.to_pandas()

    def collect(sub) -> tuple[dict, dict]:
        ks, cs = {}, {}
        for s in SETS:
            part = sub[sub["set"] == s].sort_values("k")
            ks[s] = part["k"].to_numpy()
            cs[s] = {sig: part[f"{sig}_re"].to_numpy() + 1j * part[f"{sig}_im"].to_numpy()
                     for sig in SIGNALS}
        return ks, cs

    try:
        k, coefs = collect(df[df["run"] == -1])
        per_run = None
        n_runs = int(meta["n_runs"])
        if meta.get("has_per_run"):
            per_run = {s: {sig: np.zeros((n_runs, k[s].size), complex) for sig in SIGNALS} for s in SETS}
            for r in range(n_runs):
                kr, cr = collect(df[df["run"] == r])
                for s in SETS:
                    if not np.array_equal(kr[s], k[s]):
                        raise DataError(f"{path}: run {r} has other harmonics than the average at set {s!r}")
                    for sig in SIGNALS:
                        per_run[s][sig][r] = cr[s][sig]
        return FrequencyData(k, coefs, float(meta["base_period"]),
                             ControlledElement.from_dict(meta["plant"]),
                             float(meta.get("preview_time", 0.0)), n_runs, per_run, meta.get("meta", {}))
    except DataError as exc:
        msg = str(exc)
        raise DataError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
    except KeyError as exc:
        raise DataError(f"{path}: metadata lacks key {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:  # a value of the wrong type, e.g. a string number
        raise DataError(f"{path}: frequency-data metadata has a value of the wrong type "
                        f"({exc}); allowed: numbers as JSON numbers") from None


def from_time_signals(signals: Mapping[str, np.ndarray], *, fs: float, base_period: float,
                      k_t, k_d=(), omega_max: float | None = None,
                      plant: ControlledElement, preview_time: float = 0.0,
                      meta: Mapping[str, Any] | None = None) -> FrequencyData:
    """Frequency data of one run from its measurement window.

    Parameters
    ----------
    signals : mapping signal → samples
        ``f_t, f_d, u, x, e`` over exactly one base period (``base_period·fs`` samples),
        starting at the start of the measurement window.
    fs : float
        Sample rate (Hz).
    base_period : float
        T (s).
    k_t, k_d : int arrays
        Target and disturbance harmonics.
    omega_max : float, optional
        Highest remnant frequency kept (rad/s); default: up to Nyquist.
    """
    n = int(round(base_period * fs))
    if abs(n - base_period * fs) > 1e-6 * n:
        raise DataError(f"base period {base_period} s is not an integer number of samples at {fs} Hz")
    arrays = {}
    for sig in SIGNALS:
        if sig not in signals:
            raise DataError(f"missing signal {sig!r}")
        a = np.asarray(signals[sig], dtype=float)
        if a.shape != (n,):
            raise DataError(f"signal {sig!r} has {a.size} samples; one base period is {n}")
        if not np.all(np.isfinite(a)):
            raise DataError(f"signal {sig!r} contains NaN or infinite samples")
        arrays[sig] = a
    k_t = np.asarray(k_t, dtype=np.int64)
    k_d = np.asarray(k_d, dtype=np.int64)
    full = {sig: all_coefficients(a) for sig, a in arrays.items()}
    top = highest_harmonic(n)  # DC and Nyquist left out, as in every run variance
    k_max = top if omega_max is None else min(top, int(np.floor(omega_max * base_period / (2 * np.pi))))
    forcing = np.union1d(k_t, k_d)
    k_n = np.setdiff1d(np.arange(1, k_max + 1), forcing)
    k = {"t": k_t, "d": k_d, "n": k_n}
    coefs = {s: {sig: full[sig][k[s]] for sig in SIGNALS} for s in SETS}
    return FrequencyData(k, coefs, base_period, plant, preview_time, 1,
                         {s: {sig: v[None, :] for sig, v in c.items()} for s, c in coefs.items()},
                         dict(meta or {}))


def average_runs(runs: Sequence[FrequencyData], *, meta: Mapping[str, Any] | None = None) -> FrequencyData:
    """Phase-corrected frequency-domain average of single runs (Paper II Sec. IV-B5).

    At ω_t every run's coefficients are multiplied by ``exp(−j(arg F_t,k + π/2))`` — a
    rotation by minus that run's target phase, measured from its own F_t — so that every
    run's target coefficient becomes the phase-zero ``A_k·e^{−jπ/2}``; then all runs are
    averaged.  At ω_d and ω_n coefficients are averaged as they are (the disturbance
    realisation is the same in every run).  Noiseless runs are left unchanged apart from
    that rotation.
    """
    runs = list(runs)
    if not runs:
        raise DataError("average_runs needs at least one run")
    first = runs[0]
    for i, r in enumerate(runs[1:], 1):
        for s in SETS:
            if not np.array_equal(r.k[s], first.k[s]):
                raise DataError(f"run {i} has other harmonics than run 0 at set {s!r}")
        if r.base_period != first.base_period:
            raise DataError(f"run {i} has base period {r.base_period} s, run 0 {first.base_period} s")
        if r.plant != first.plant:
            raise DataError(f"run {i} has plant {r.plant.describe()}, run 0 {first.plant.describe()}")
    stacked: dict[str, dict[str, np.ndarray]] = {}
    for s in SETS:
        stacked[s] = {}
        for sig in SIGNALS:
            rows = []
            for r in runs:
                rows.append(r.per_run[s][sig] if r.per_run is not None else r.coefs[s][sig][None, :])
            stacked[s][sig] = np.concatenate(rows, axis=0)
    ft = stacked["t"]["f_t"]
    if ft.size:
        mag = np.abs(ft)
        if np.any(mag == 0):
            raise DataError("a run has no target power at a target frequency; cannot phase-correct")
        rot = np.conj(ft / mag) * np.exp(-0.5j * np.pi)
        for sig in SIGNALS:
            stacked["t"][sig] = stacked["t"][sig] * rot
    n_runs = stacked["t"]["f_t"].shape[0]
    coefs = {s: {sig: v.mean(axis=0) for sig, v in d.items()} for s, d in stacked.items()}
    merged_meta = dict(first.meta)
    merged_meta.update(meta or {})
    return FrequencyData(first.k, coefs, first.base_period, first.plant, first.preview_time,
                         n_runs, stacked, merged_meta)
