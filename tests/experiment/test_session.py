"""Whole sessions with the virtual operator (fast mode), resume, refusal, replay."""

import json

import numpy as np
import pytest

from hoid.exitcodes import ExitCode

from experiment import runfile as rf
from experiment.manifest_writer import SessionExistsError
from experiment.replay import replay_run
from experiment.session import Session, SessionOptions


def _opts(tmp_path, **kw):
    return SessionOptions(tmp_path, "S02", input_kind="virtual", fast=True,
                          log=lambda s: None, **kw)


def test_fast_session_stops_resumes_and_completes(tmp_path, smoke_spec):
    assert Session(smoke_spec, _opts(tmp_path, stop_after_runs=2)).run() == ExitCode.RESUMABLE
    subj = tmp_path / "S02"
    m = json.loads((subj / "session.json").read_text())
    assert [r["status"] for r in m["runs"]] == ["complete", "complete"]
    assert m["state"] == "in_progress"
    with pytest.raises(SessionExistsError, match="--resume"):
        Session(smoke_spec, _opts(tmp_path)).run()
    assert Session(smoke_spec, _opts(tmp_path, resume=True)).run() == 0
    m = json.loads((subj / "session.json").read_text())
    assert m["state"] == "complete"
    # subject 2 gets Williams row 2 of the two smoke conditions
    assert m["plan"]["order"] == ["DI-t", "SI-td"] and m["plan"]["order_source"] == "williams"
    idx = [r["run_index"] for r in m["runs"]]
    assert idx == list(range(1, len(idx) + 1))  # nothing run twice across the resume
    files = sorted(p.name for p in subj.glob("*.parquet"))
    assert files == sorted(r["file"] for r in m["runs"])
    # no journals or temporaries left; the session lock file stays (empty, released)
    from experiment.runfile.lock import LOCK_NAME

    assert [p.name for p in subj.glob(".*")] == [LOCK_NAME]
    assert (subj / LOCK_NAME).stat().st_size == 0
    for name, st in m["conditions"].items():
        assert st["done"] and len(st["measurement_runs"]) == smoke_spec.plan.measurement_runs
        for i in st["measurement_runs"]:
            rec = next(r for r in m["runs"] if r["run_index"] == i)
            run = rf.read_run(subj / rec["file"])
            assert run.phase == "measurement" and run.meta["recorded_phase"] == "training"
            assert run.condition["name"] == name and run.status == "complete"
            # one base period of the smoke forcing after the 2 s run-in
            assert len(run.measurement()) == 3000
    meas = rf.find_runs(tmp_path, phase="measurement")
    assert len(meas) == 2 * smoke_spec.plan.measurement_runs
    assert [rf.read_meta(p)["run_index"] for p in meas] == sorted(
        i for st in m["conditions"].values() for i in st["measurement_runs"])
    assert rf.find_runs(subj, phase="familiarisation", condition="DI-t", status=None)
    for p in subj.glob("*.parquet"):
        res = replay_run(p)
        assert res.ok and res.max_dx == 0.0, res.summary()  # same arithmetic: bit-exact


def test_run_metadata_is_self_contained(tmp_path, smoke_spec):
    Session(smoke_spec, _opts(tmp_path, stop_after_runs=1)).run()
    (p,) = (tmp_path / "S02").glob("*.parquet")
    run = rf.read_run(p)
    meta = run.meta
    assert meta["protocol"]["name"] == "smoke" and len(meta["protocol"]["sha256"]) == 64
    assert meta["plant"]["kind"] == "DI" and meta["preview_time"] == 2.0
    assert meta["input"]["kind"] == "virtual" and meta["input"]["virtual"]["theta"]["K_e"] == 0.33
    assert meta["software"]["version"] and meta["timing"]["mode"] == "fast"
    tg = meta["forcing"]["target"]
    ft = np.sin(np.outer(run["t"], tg["omega"]) + tg["phase"]) @ np.asarray(tg["amplitude"])
    np.testing.assert_allclose(run["f_t"], ft, rtol=0, atol=1e-12)  # the metadata is the signal
    assert meta["forcing"]["disturbance"] is None and not run["f_d"].any()  # DI-t: f_t only
    np.testing.assert_array_equal(run["e"], run["f_t"] - run["x"])


def test_replay_detects_tampering(tmp_path, smoke_spec):
    Session(smoke_spec, _opts(tmp_path, stop_after_runs=1)).run()
    (p,) = (tmp_path / "S02").glob("*.parquet")
    run = rf.read_run(p)
    cols = dict(run.columns)
    cols["x"] = cols["x"].copy()
    cols["x"][1000] += 1e-6  # one sample off by a micro-inch
    bad = rf.write_run(tmp_path / "S02_DI-t_fam_r099.parquet", cols, run.meta)
    res = replay_run(bad)
    assert not res.ok and res.max_dx == pytest.approx(1e-6, rel=1e-3)


def test_not_steady_after_max_runs_is_accepted_unattended(tmp_path, smoke_spec):
    from experiment.plan import SteadyRule

    # a tolerance no real run meets: every condition ends at max_runs = 3
    spec = smoke_spec.with_timing(run_in=0.5, measurement=2.0).with_plan(
        training=SteadyRule(window=2, tolerance=1e-9, min_runs=2, max_runs=3))
    assert Session(spec, _opts(tmp_path)).run() == 0
    m = json.loads((tmp_path / "S02" / "session.json").read_text())
    for name, st in m["conditions"].items():
        runs = [r for r in m["runs"] if r["condition"] == name]
        assert [r["phase"] for r in runs] == ["familiarisation", "training", "measurement",
                                              "measurement"]
        assert st["steady"] is False and "max_runs" in st["decision"]
        assert st["measurement_runs"] == [r["run_index"] for r in runs[-2:]]


def test_render_single_frames(tmp_path, smoke_spec):
    from experiment.replay import render_run

    spec = smoke_spec.with_timing(run_in=0.5, measurement=1.5)
    Session(spec, _opts(tmp_path, stop_after_runs=1)).run()
    (p,) = (tmp_path / "S02").glob("*.parquet")
    files = render_run(p, tmp_path / "frames", every_s=0.5, strip=False, size=(240, 150))
    assert [f.name for f in files] == [f"frame_{k:06d}.png" for k in (0, 50, 100, 150)]
    import pygame

    assert pygame.image.load(str(files[0])).get_size() == (240, 150)
