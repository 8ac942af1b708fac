"""Replay a run file: re-simulate the plant from the logged ``u`` and ``f_d``, check ``x``
and ``e``; optionally redraw what the subject saw, offscreen.

The plant is stepped with the same code as during the run
(:class:`experiment.plant.PlantStepper`, exact ZOH of ``H_ce`` from the file's ``plant``
metadata), so a faithful file reproduces ``x`` to the last bit; the check allows
``rtol = 1e-12`` relative to the signal's peak (a few float64 ulps of accumulated
round-off) for files written by other software.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hoid.atomic import atomic_file
from hoid.errors import HoidError, OutputError, ParameterError, output_error
from hoid.models.plants import ControlledElement

from experiment import runfile as rf
from experiment.plant import simulate_plant
from experiment.runfile.checks import signal_check, target_from_meta

__all__ = ["ReplayResult", "replay_run", "render_run", "MAX_EVERY_S"]

#: largest time between rendered frames, s (a run is at most a few minutes)
MAX_EVERY_S = 3600.0


@dataclass(frozen=True)
class ReplayResult:
    """Outcome of a replay: the largest deviations (inch) and whether they are within
    tolerance; ``n`` samples compared."""

    path: Path
    n: int
    max_dx: float
    max_de: float
    max_df_t: float
    tol: float
    ok: bool
    #: data checksum: "ok" (format version 2 on; a mismatch is refused by the reader) or
    #: "none" (format version 1, written before checksums)
    checksum: str = "ok"

    def summary(self) -> str:
        verdict = "OK" if self.ok else "MISMATCH"
        check = ("checksum ok" if self.checksum == "ok"
                 else "no checksum (format version 1)")
        return (f"{verdict}: {self.path.name}: {self.n} samples, max |Δx| = {self.max_dx:.3g}, "
                f"max |Δe| = {self.max_de:.3g}, max |Δf_t| = {self.max_df_t:.3g} inch "
                f"(tolerance {self.tol:.3g} inch), {check}")


def replay_run(path: str | os.PathLike, *, rtol: float = 1e-12) -> ReplayResult:
    """Re-simulate ``x = H_ce·(u + f_d)`` and ``e = f_t − x``; compare with the file.

    ``f_t`` is also recomputed from the forcing metadata (sum of sines), to
    :data:`~experiment.runfile.checks.FT_RTOL` of the summed amplitudes: the run computed
    it with the same formula but possibly a different summation order.  A run without
    samples, with a gap in ``k`` or with a NaN/inf sample is refused
    (:func:`experiment.runfile.checks.signal_check`).
    """
    run = rf.read_run(path)
    # k without gaps, finite samples, e = f_t - x, f_t = declared forcing (shared with analysis)
    sig = signal_check(run.columns, run.meta, run.path, rtol=rtol)
    plant = _plant(run)
    x = simulate_plant(plant, run.fs, run["u"] + run["f_d"])
    dx = float(np.max(np.abs(x - run["x"]), initial=0.0))
    # e recomputed from the re-simulated x: a plant that does not reproduce x shows in both
    de = max(sig.max_de, float(np.max(np.abs((run["f_t"] - x) - run["e"]), initial=0.0)))
    ok = dx <= sig.tol_e and de <= sig.tol_e and sig.max_df_t <= sig.tol_f_t
    return ReplayResult(Path(path), len(run), dx, de, sig.max_df_t, sig.tol_e, ok, run.checksum)


def _plant(run: rf.Run) -> ControlledElement:
    """The run's controlled element, or one error naming the file and the key."""
    spec = run.meta.get("plant")
    if spec is None:
        raise rf.RunFileError(f"{run.path}: run metadata plant is missing; allowed: an object "
                              "{kind, K, num, den} (replay re-simulates the plant)")
    try:
        return ControlledElement.from_dict(spec)
    except (HoidError, ValueError, TypeError, KeyError) as exc:
        raise rf.RunFileError(f"{run.path}: run metadata plant = {spec!r} is invalid "
                              f"({exc}); allowed: kind, K, num, den") from None


def render_run(path: str | os.PathLike, out: str | os.PathLike, *, every_s: float = 1.0,
               start_s: float = 0.0, stop_s: float | None = None, size: tuple[int, int] = (480, 300),
               strip: bool = True, columns: int = 8) -> list[Path]:
    """Redraw a run offscreen (SDL dummy driver): frames as PNGs and/or one strip image.

    Parameters
    ----------
    out : path
        With ``strip`` the PNG file of the strip (a grid of thumbnails, ``columns``
        wide); otherwise a folder for ``frame_<k>.png`` files.
    every_s, start_s, stop_s : float
        Which instants to draw, s.
    size : (int, int)
        Size of each frame, px; the scale follows the run's ``px_per_inch`` relative to
        its recorded window width.
    """
    every_s, start_s = float(every_s), float(start_s)
    if not (math.isfinite(every_s) and 1e-3 <= every_s <= MAX_EVERY_S):
        raise ParameterError(f"--every {every_s:g} s is not allowed; allowed: "
                             f"{1e-3:g} to {MAX_EVERY_S:g} s between frames")
    if not (math.isfinite(start_s) and start_s >= 0):
        raise ParameterError(f"start {start_s:g} s is not allowed; allowed: a time >= 0 s")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    import pygame

    from experiment.display import Renderer

    run = rf.read_run(path)
    meta = run.meta
    fs = run.fs
    from experiment.config import DisplayConfig

    dflt = DisplayConfig()
    disp = meta.get("display") or {}
    if not disp.get("px_per_inch"):  # not rendered (fast mode): the default screen geometry
        disp = {"px_per_inch": dflt.px_per_inch, "width_px": dflt.width_px,
                "orientation": dflt.orientation, "time_scale_in_per_s": dflt.time_scale_in_per_s}
    # same picture as the subject's screen, scaled down to the frame width
    ppi = float(disp["px_per_inch"]) * size[0] / float(disp["width_px"])
    r = Renderer(size, ppi, disp.get("orientation", "up"), float(disp.get("time_scale_in_per_s", 2.0)))
    n_prev = int(round(float(meta.get("preview_time") or 0.0) * fs))
    # the preview beyond the last logged sample comes from the forcing metadata
    t_all = np.arange(len(run) + n_prev) / fs
    ft = target_from_meta(meta, t_all, run.path)[0]
    stop = len(run) / fs if stop_s is None else min(stop_s, len(run) / fs)
    ks = [int(round(t * fs)) for t in np.arange(start_s, stop, every_s)]
    ks = [k for k in ks if 0 <= k < len(run)]
    pygame.display.init()
    pygame.font.init()
    out = Path(out)
    frames = []
    for k in ks:
        s = pygame.Surface(size)
        r.draw_tracking(s, meta["display_mode"], ft[k:k + n_prev + 1], fs, float(run["x"][k]))
        label = r.font(18).render(f"t = {k / fs:6.2f} s", True, (150, 150, 160))
        s.blit(label, (6, 6))
        frames.append((k, s))
    written: list[Path] = []
    if strip:
        cols = max(1, min(columns, len(frames)))
        rows = (len(frames) + cols - 1) // cols
        sheet = pygame.Surface((cols * size[0], max(1, rows) * size[1]))
        for i, (_, s) in enumerate(frames):
            sheet.blit(s, ((i % cols) * size[0], (i // cols) * size[1]))
        _save_png(sheet, out)
        written.append(out)
    else:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise output_error(out, exc) from None
        for k, s in frames:
            p = out / f"frame_{k:06d}.png"
            _save_png(s, p)
            written.append(p)
    return written


def _save_png(surface: Any, path: Path) -> None:
    """Write a PNG crash-safely (a new file under a random name, then renamed)."""
    import pygame

    if path.suffix.lower() != ".png":
        raise ParameterError(f"--render {path}: allowed: a .png file name (or a folder "
                             "with --frames)")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_file(path) as fh:
            pygame.image.save(surface, fh, path.name)
    except OSError as exc:
        raise output_error(path.parent, exc) from None
    except pygame.error as exc:
        raise OutputError(f"{path}: cannot write the image ({exc}); allowed: a .png path "
                          "in a writable folder") from None


def describe(res: ReplayResult) -> dict[str, Any]:
    return {"path": str(res.path), "n": res.n, "max_dx": res.max_dx, "max_de": res.max_de,
            "max_df_t": res.max_df_t, "tol": res.tol, "ok": res.ok, "checksum": res.checksum}
