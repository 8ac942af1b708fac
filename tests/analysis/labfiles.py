"""Recordings of "another lab", written from the suite's simulator so that the analysis of
the imported files can be checked against the known operator: a 1-DOF slider task, plant
1/s, 60 Hz, 0.5 s preview, 11 target sines with 1/f amplitudes and a disturbance at the
plant input, in the file styles labs publish (CSV with '#' comment lines, NPZ object
arrays of ragged trials, MATLAB v5 nested structs, MATLAB v7.3 written by h5py in
MATLAB's own layout)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hoid.forcing import Multisine
from hoid.models.operator import PreviewModel
from hoid.models.plants import single_integrator
from hoid.models.remnant import RemnantSpec
from hoid.simulate import simulate_time

FS, T, RUN_IN, TAU_P = 60.0, 60.0, 5.0, 0.5
K_T = np.array([3, 5, 7, 11, 17, 25, 37, 55, 83, 123, 151])   # 0.31–15.8 rad/s
K_D = K_T + 1
THETA = dict(K_e=1.25, tau_v=0.23, omega_nms=13.0, zeta_nms=0.13, K_f=1.0, tau_f=0.45, T_lf=0.15)
M_PER_INCH = 1 / 39.37


@dataclass
class Trial:
    t: np.ndarray
    f_t: np.ndarray
    f_d: np.ndarray
    x: np.ndarray
    u: np.ndarray


def forcing(seed: int = 5) -> tuple[Multisine, Multisine]:
    rng = np.random.default_rng(seed)
    w_t, w_d = 2 * np.pi * K_T / T, 2 * np.pi * K_D / T
    ft = Multisine(K_T, 0.12 / w_t, rng.uniform(0, 2 * np.pi, K_T.size), T)
    fd = Multisine(K_D, 0.1 / w_d, rng.uniform(0, 2 * np.pi, K_D.size), T)
    return ft, fd


def negated(ms: Multisine) -> Multisine:
    return Multisine(ms.harmonics, ms.amplitudes, np.asarray(ms.phases) + np.pi, ms.base_period)


def simulate(n: int, *, seed: int = 0, target_signs=None) -> list[Trial]:
    """``n`` trials of ``RUN_IN + T + 2`` s (the lab recorded 2 s past the end of the
    measurement window); ``target_signs[i] = -1`` flips trial i's target (as that lab did)."""
    ft, fd = forcing()
    out = []
    for i in range(n):
        sgn = (target_signs or [1] * n)[i]
        r = simulate_time(single_integrator(1.0), PreviewModel("SI", "preview"), THETA,
                          ft if sgn > 0 else negated(ft), fd, fs=FS, run_in=RUN_IN + 2.0, remnant=RemnantSpec(0.2),
                          seed=seed + i, preview_time=TAU_P)
        out.append(Trial(r.t, r.f_t, r.f_d, r.x, r.u))
    return out


def sine_table(ms: Multisine) -> str:
    return (f"harmonics = {list(map(int, ms.harmonics))}\namplitudes = {list(map(float, ms.amplitudes))}\n"
            f"phases = {list(map(float, ms.phases))}\n")


def write_csv(path: Path, tr: Trial, *, jitter: float = 0.0, late_u: int = 0, seed: int = 0) -> None:
    """CSV with '#' comment lines, a header, time in ms with ``jitter`` s of clock noise,
    position in metres, and the stick recorded ``late_u`` samples late."""
    rng = np.random.default_rng(seed)
    t = tr.t + rng.uniform(-jitter, jitter, tr.t.size)
    u = np.concatenate([np.zeros(late_u), tr.u])[:tr.u.size]
    lines = ["# slider tracking task, lab recording format 2.1",
             "# plant 1/s, 60 Hz, preview 0.5 s",
             "# columns: time (ms), target (in), position (m), stick (-), disturbance (in)",
             "time_ms,target,pos_m,stick,dist"]
    lines += [f"{a * 1e3:.6f},{b:.9g},{c:.9g},{d:.9g},{e:.9g}"
              for a, b, c, d, e in zip(t, tr.f_t, tr.x * M_PER_INCH, u, tr.f_d)]
    path.write_text("\n".join(lines) + "\n")


def write_npz(path: Path, trials: list[Trial]) -> None:
    """Object arrays: one ragged array per trial under each key (needs allow_pickle)."""
    def obj(get):
        a = np.empty(len(trials), dtype=object)
        for i, tr in enumerate(trials):
            a[i] = get(tr)
        return a

    np.savez(path, target=obj(lambda r: r.f_t), pos=obj(lambda r: r.x), stick=obj(lambda r: r.u),
             dist=obj(lambda r: r.f_d), fs=np.float64(FS))


def write_mat_v5(path: Path, trials: list[Trial], ft: Multisine, fd: Multisine) -> None:
    """MATLAB v5: ``data.trial(i).{target,pos,stick,dist}`` and ``data.forcing.{k_t,A_t,phi_t,...}``."""
    from scipy.io import savemat

    st = np.empty((1, len(trials)), dtype=[("target", object), ("pos", object), ("stick", object),
                                           ("dist", object)])
    for i, tr in enumerate(trials):
        st[0, i] = (tr.f_t.reshape(1, -1), tr.x.reshape(1, -1), tr.u.reshape(1, -1), tr.f_d.reshape(1, -1))
    savemat(path, {"data": {"trial": st, "fs": FS,
                            "forcing": {"k_t": np.asarray(ft.harmonics, float), "A_t": np.asarray(ft.amplitudes),
                                        "phi_t": np.asarray(ft.phases), "k_d": np.asarray(fd.harmonics, float),
                                        "A_d": np.asarray(fd.amplitudes), "phi_d": np.asarray(fd.phases)}}})


def write_mat_v73(path: Path, trials: list[Trial]) -> None:
    """MATLAB v7.3 as MATLAB writes it: an HDF5 file with a 512-byte header block,
    ``data`` a struct group, ``data.trial`` a 1×n struct array whose fields are datasets
    of object references into ``#refs#``, row vectors stored transposed (n×1)."""
    import h5py

    with h5py.File(path, "w", userblock_size=512) as f:
        refs = f.create_group("#refs#")
        data = f.create_group("data")
        data.attrs["MATLAB_class"] = np.bytes_("struct")
        trial = data.create_group("trial")
        trial.attrs["MATLAB_class"] = np.bytes_("struct")
        for field, get in (("target", lambda r: r.f_t), ("pos", lambda r: r.x),
                           ("stick", lambda r: r.u), ("dist", lambda r: r.f_d)):
            rr = []
            for i, tr in enumerate(trials):
                ds = refs.create_dataset(f"{field}{i}", data=get(tr).reshape(-1, 1))  # 1×N in MATLAB
                ds.attrs["MATLAB_class"] = np.bytes_("double")
                rr.append(ds.ref)
            d = trial.create_dataset(field, data=np.array(rr, dtype=h5py.ref_dtype).reshape(-1, 1))
        fs = data.create_dataset("fs", data=np.array([[FS]]))
        fs.attrs["MATLAB_class"] = np.bytes_("double")
        del d
    head = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Dec 21 10:00:00 2026 HDF5 schema 1.00 ."
    with open(path, "r+b") as fh:
        fh.write(head.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02IM")


def mapping_head(subject: str = "P07") -> str:
    return (f'subject = "{subject}"\nfs = {FS}\nrun_in = {RUN_IN}\nmeasurement = {T}\npreview_time = {TAU_P}\n'
            'plant = { num = [1.0], den = [1.0, 0.0] }\n')
