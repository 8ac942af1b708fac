"""``analysis import``: the command-line face of :mod:`analysis.importing`."""

from __future__ import annotations

import sys

from hoid.exitcodes import ExitCode

__all__ = ["run_import"]


def _sign(v: float) -> str:
    return "+1" if v > 0 else "-1"


def run_import(a) -> int:
    """Import (or, with ``--dry-run``, only check and print) the trials of a mapping.

    Exit status: 0 written (duplicates skipped are listed on stderr), 3 a fault (one line;
    nothing written), 6 the data folder not writable or the subject folder in use by a
    session, resume, recover or import (one line naming it; nothing written).  A dry run
    takes no lock and says in its last line when the folder is in use.
    """
    from analysis.importing import import_recordings
    from experiment.runfile.lock import describe_holder
    from hoid.errors import DataError, output_error

    try:
        res = import_recordings(a.mapping, a.out, dry_run=a.dry_run, on_duplicate=a.on_duplicate)
    except DataError:
        raise
    except OSError as exc:
        raise output_error(a.out, exc) from None
    if a.dry_run:
        for pr in res.written + [p for p, _ in res.skipped]:
            m = pr.info.get("time", {})
            extra = ""
            if m:
                extra = (f", time column jitter {m['jitter_s'] * 1e3:.3g} ms"
                         + (" (resampled)" if m.get("resampled") else ""))
            if pr.info.get("shift"):
                extra += ", shift " + ", ".join(f"{s} {k:+d}" for s, k in pr.info["shift"].items())
            d = pr.forcing["disturbance"]
            fate = f"-> {pr.name}" if pr.name else f"skipped (already imported as {pr.duplicate_of})"
            print(f"{pr.label}: subject {res.folder.name}, condition {pr.spec.condition}, "
                  f"{pr.duration:.2f} s at {pr.fs:g} Hz, run-in {pr.run_in:g} s{extra}; forcing "
                  f"{pr.forcing_from}: {pr.check}; target sign {_sign(pr.spec.target_sign)}, "
                  f"disturbance {('sign ' + _sign(pr.spec.disturbance_sign)) if d else 'none'} {fate}")
        for label, line in res.refused:
            print(f"refused: {line}", file=sys.stderr)
        busy = ""
        if res.in_use is not None:
            busy = (f"; {res.folder} is in use by {describe_holder(res.in_use)}: importing now "
                    f"would be refused (exit status {int(ExitCode.IO)})")
        print(f"{res.folder.name}: {len(res.written)} run files would be written to {res.folder}, "
              f"{len(res.skipped)} skipped, {len(res.refused)} refused (dry run: nothing written)"
              + busy)
        return ExitCode.DATA if res.refused else ExitCode.OK
    print(f"{res.folder.name}: {len(res.written)} run files added -> {res.folder}"
          + (f" ({len(res.skipped)} already imported, skipped)" if res.skipped else ""))
    return ExitCode.OK

