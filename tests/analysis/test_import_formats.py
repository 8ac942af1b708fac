"""Other labs' files imported as they are, through the command line as a researcher types
it: CSV with '#' comment lines, a time column in ms with clock jitter and a stick stream
recorded 2 samples late; NPZ object arrays of ragged trials (opt-in); MATLAB v7.3 written
by h5py in MATLAB's layout; MATLAB v5 nested structs with the forcing read from the file.
Imports add to a subject, never replace; the forcing is checked against the recording.

The recordings come from the suite's simulator (tests/analysis/labfiles.py), so the
imported signals are compared with the simulated ones, and the analysed DFs with the
known operator."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.__main__ import main
from experiment.runfile import read_run
from hoid.exitcodes import ExitCode

sys.path.insert(0, str(Path(__file__).parent))
import labfiles as L  # noqa: E402


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """Three simulated trials (the second with the target sign flipped) in every file style."""
    d = tmp_path_factory.mktemp("lab")
    ft, fd = L.forcing()
    trials = L.simulate(3, target_signs=[1, -1, 1])
    for i, tr in enumerate(trials):
        L.write_csv(d / f"run{i + 1}.csv", tr, jitter=0.002 if i == 0 else 0.0, late_u=2, seed=i)
    L.write_npz(d / "trials.npz", trials)
    L.write_mat_v5(d / "v5.mat", trials, ft, fd)
    L.write_mat_v73(d / "v73.mat", trials)
    tables = "[forcing.target]\n" + L.sine_table(ft) + "[forcing.disturbance]\n" + L.sine_table(fd)
    (d / "csv.toml").write_text(L.mapping_head() + (
        '[format]\ncomment = "#"\n'
        '[time]\nname = "time_ms"\nscale = 0.001\ntolerance = 0.003\n'
        '[columns]\nf_t = { name = "target" }\nx = { name = "pos_m", scale = 39.37 }\n'
        'u = { name = "stick", shift = 2 }\nf_d = { name = "dist" }\n') + tables +
        '[[runs]]\nfile = "run1.csv"\ncondition = "SI-td"\n'
        '[[runs]]\nfile = "run2.csv"\ncondition = "SI-td"\ntarget_sign = -1\n'
        '[[runs]]\nfile = "run3.csv"\ncondition = "SI-td"\n')
    (d / "npz.toml").write_text(L.mapping_head() + (
        '[format]\nallow_pickle = true\n'
        '[columns]\nf_t = "target"\nx = "pos"\nu = "stick"\nf_d = "dist"\n') + tables +
        '[[runs]]\nfile = "trials.npz"\ncondition = "SI-td"\ntrial = 1\n'
        '[[runs]]\nfile = "trials.npz"\ncondition = "SI-td"\ntrial = 2\ntarget_sign = -1\n'
        '[[runs]]\nfile = "trials.npz"\ncondition = "SI-td"\ntrial = 3\n')
    return d, ft, fd, trials


def _manifest(folder: Path) -> dict:
    return json.loads((folder / "session.json").read_text())


def _run_files(folder: Path) -> list[Path]:
    return [folder / r["file"] for r in _manifest(folder)["runs"]]


def _window(path: Path) -> dict[str, np.ndarray]:
    r = read_run(path)
    i0, n = int(L.RUN_IN * L.FS), int(L.T * L.FS)
    return {c: r[c][i0:i0 + n] for c in ("f_t", "f_d", "x", "u", "e")}


def _exact_H_cl_t(omega: np.ndarray) -> np.ndarray:
    """X/F_t of the simulated operator and plant: H_ce H_ot/(1 + H_ce H_ox)."""
    from hoid.models.operator import PreviewModel
    from hoid.models.plants import single_integrator

    m = PreviewModel("SI", "preview")
    th = m.vector(L.THETA)
    ce = single_integrator(1.0).freqresp(omega)
    return ce * m.H_ot(omega, th) / (1 + ce * m.H_ox(omega, th))


@pytest.mark.slow
def test_csv_with_comments_and_npz_objects_into_one_subject(lab, tmp_path, capsys):
    d, ft, fd, trials = lab
    data = tmp_path / "data"
    assert main(["import", str(d / "csv.toml"), "--out", str(data)]) == 0
    assert main(["import", str(d / "npz.toml"), "--out", str(data)]) == 0
    out = capsys.readouterr()
    assert "P07: 3 run files added" in out.out
    # the pickle warning: one line naming the file
    warn = [ln for ln in out.err.splitlines() if "allow_pickle" in ln]
    assert len(warn) == 1 and "trials.npz" in warn[0] and "runs code" in warn[0]
    folder = data / "P07"
    files = _run_files(folder)
    assert len(files) == 6 and all(f.is_file() for f in files)      # the first import kept
    assert [r["run_index"] for r in _manifest(folder)["runs"]] == [1, 2, 3, 4, 5, 6]
    # the same trial through CSV (comments, ms, metres, u 2 samples late) and NPZ: the same
    # signals, equal to the simulated ones (CSV holds 9 significant digits)
    for i in range(3):
        a, b = _window(files[i]), _window(files[3 + i])
        tr = trials[i]
        i0 = int(L.RUN_IN * L.FS)
        n = int(L.T * L.FS)
        for s, ref in (("f_t", tr.f_t), ("x", tr.x), ("u", tr.u), ("f_d", tr.f_d)):
            np.testing.assert_allclose(b[s], ref[i0:i0 + n], rtol=0, atol=0)        # NPZ: exact
            np.testing.assert_allclose(a[s], ref[i0:i0 + n], rtol=1e-8, atol=1e-9)  # CSV: 9 digits
    meta = read_run(files[0]).meta["extra"]["import"]
    assert meta["shift"] == {"u": 2}
    # ±2 ms uniform clock noise; the fitted grid's offset and slope add microseconds
    assert 1.9e-3 < meta["time"]["jitter_s"] <= 2.05e-3 and not meta["time"]["resampled"]
    assert read_run(files[1]).meta["forcing"]["target"]["sign"] == -1
    # analysis of all six runs; the flipped-target runs average with the others (the
    # target phase rotation removes the sign)
    assert main(["subject", str(folder), "--out", str(tmp_path / "out"), "--methods", "none",
                 "--no-report"]) == 0
    summ = pd.read_parquet(tmp_path / "out" / "P07" / "summary.parquet")
    assert list(summ["condition"]) == ["SI-td"] and list(summ["n_runs"]) == [6]
    dfs = pd.read_parquet(tmp_path / "out" / "P07" / "dfs.parquet")
    h = dfs[dfs["df"] == "H_cl_t"]
    w = h["omega"].to_numpy()
    H = h["re"].to_numpy() + 1j * h["im"].to_numpy()
    err = np.abs(H - _exact_H_cl_t(w))
    # against the known operator: the error is the remnant (noise ratio 0.2) of 3
    # independent trials (each imported twice). Regression tripwire: |ΔH_cl,t| observed
    # at most 0.082 at these 11 frequencies (|H_cl,t| from 1.0 down to 0.1); bound 0.15.
    # A 39.37 scale not applied would be off by ~1, a 2-sample shift not undone by
    # 0.5 rad (29°) at 15.8 rad/s.
    assert np.all(err <= 0.15), np.c_[w, err]


@pytest.mark.slow
def test_same_mapping_twice_skips_and_refuse_refuses(lab, tmp_path, capsys):
    d = lab[0]
    data = tmp_path / "data"
    assert main(["import", str(d / "csv.toml"), "--out", str(data)]) == 0
    before = (data / "P07" / "session.json").read_bytes()
    capsys.readouterr()
    assert main(["import", str(d / "csv.toml"), "--out", str(data)]) == 0
    out = capsys.readouterr()
    assert "0 run files added" in out.out and "3 already imported, skipped" in out.out
    skipped = [ln for ln in out.err.splitlines() if ln.startswith("skipped:")]
    assert len(skipped) == 3 and "run1.csv: already imported as P07_SI-td_meas_r001.parquet" in skipped[0]
    assert (data / "P07" / "session.json").read_bytes() == before
    assert main(["import", str(d / "csv.toml"), "--out", str(data), "--on-duplicate", "refuse"]) == ExitCode.DATA
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run1.csv" in err[0] and "refuse" in err[0] and "nothing written" in err[0]
    # a run id seen before: the same trial re-exported (another checksum) is skipped too
    shutil.copy(d / "run3.csv", tmp_path / "run3b.csv")
    with open(tmp_path / "run3b.csv", "a") as f:
        f.write("# re-exported\n")
    text = (d / "csv.toml").read_text()
    first = text.replace('file = "run1.csv"\ncondition = "SI-td"\n',
                         'file = "run1.csv"\ncondition = "SI-td"\nrun_id = "S7-T3"\n')
    first = first.replace('file = "run', f'file = "{d}/run')
    (tmp_path / "a.toml").write_text(first)
    (tmp_path / "b.toml").write_text(first.split("[[runs]]")[0] +
                                     f'[[runs]]\nfile = "run3b.csv"\ncondition = "SI-td"\nrun_id = "S7-T3"\n')
    data2 = tmp_path / "data2"
    assert main(["import", str(tmp_path / "a.toml"), "--out", str(data2)]) == 0
    assert main(["import", str(tmp_path / "b.toml"), "--out", str(data2)]) == 0
    err = capsys.readouterr().err
    assert "same run_id 'S7-T3'" in err
    assert len(_manifest(data2 / "P07")["runs"]) == 3


@pytest.mark.slow
def test_matlab_v73_and_v5_nested_structs(lab, tmp_path, capsys):
    d, ft, fd, trials = lab
    head = L.mapping_head()
    (tmp_path / "v73.toml").write_text(head + (
        '[columns]\nf_t = "data.trial.target"\nx = "data.trial.pos"\nu = "data.trial.stick"\n'
        'f_d = "data.trial.dist"\n[forcing.target]\n') + L.sine_table(ft) + "[forcing.disturbance]\n"
        + L.sine_table(fd) + f'[[runs]]\nfile = "{d}/v73.mat"\ncondition = "SI-td"\ntrials = [1, 3]\n')
    # v5: explicit struct-array indices in the paths, and the forcing read from the file
    (tmp_path / "v5.toml").write_text(head + (
        '[columns]\nf_t = "data.trial(2).target"\nx = "data.trial(2).pos"\nu = "data.trial(2).stick"\n'
        'f_d = "data.trial(2).dist"\n'
        '[forcing.target]\nharmonics = "data.forcing.k_t"\namplitudes = "data.forcing.A_t"\n'
        'phases = "data.forcing.phi_t"\n'
        '[forcing.disturbance]\nharmonics = "data.forcing.k_d"\namplitudes = "data.forcing.A_d"\n'
        'phases = "data.forcing.phi_d"\n') +
        f'[[runs]]\nfile = "{d}/v5.mat"\ncondition = "SI-td"\ntarget_sign = -1\n')
    data = tmp_path / "data"
    assert main(["import", str(tmp_path / "v73.toml"), "--out", str(data)]) == 0
    assert main(["import", str(tmp_path / "v5.toml"), "--out", str(data)]) == 0
    files = _run_files(data / "P07")
    assert len(files) == 3
    i0, n = int(L.RUN_IN * L.FS), int(L.T * L.FS)
    for f, k in zip(files, (0, 2, 1)):
        w = _window(f)
        for s in ("f_t", "x", "u", "f_d"):
            np.testing.assert_array_equal(w[s], getattr(trials[k], s)[i0:i0 + n])   # float64 exact
    m = read_run(files[2]).meta["forcing"]
    np.testing.assert_allclose(m["target"]["amplitude"], ft.amplitudes, rtol=1e-15)
    np.testing.assert_allclose(m["target"]["phase"], np.asarray(ft.phases) + np.pi, rtol=1e-15)
    assert m["disturbance"]["harmonics"] == list(map(int, fd.harmonics))
    assert main(["subject", str(data / "P07"), "--out", str(tmp_path / "out"), "--methods", "none",
                 "--no-report"]) == 0
    summ = pd.read_parquet(tmp_path / "out" / "P07" / "summary.parquet")
    assert list(summ["n_runs"]) == [3]


@pytest.mark.slow
def test_dry_run_prints_and_writes_nothing(lab, tmp_path, capsys):
    d = lab[0]
    data = tmp_path / "data"
    assert main(["import", str(d / "csv.toml"), "--out", str(data), "--dry-run"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert not data.exists()
    assert len(out) == 4
    line = out[1]
    for frag in ("run2.csv", "subject P07", "condition SI-td", "66.97 s at 60 Hz", "run-in 5 s",
                 "shift u +2", "f_t ok", "f_d ok", "target sign -1", "disturbance sign +1",
                 "-> P07_SI-td_meas_r002.parquet"):
        assert frag in line, (frag, line)
    assert "time column jitter 2.0" in out[0]
    assert out[-1].endswith("(dry run: nothing written)")


@pytest.mark.slow
def test_wrong_forcing_refused_with_the_best_match(lab, tmp_path, capsys):
    d, ft, fd, _ = lab
    wrong = L.sine_table(ft).replace(str(list(map(int, ft.harmonics))),
                                     str([int(k) + 2 for k in ft.harmonics]))   # disjoint from the disturbance's k + 1
    text = (d / "csv.toml").read_text().replace(L.sine_table(ft), wrong).replace('file = "run', f'file = "{d}/run')
    (tmp_path / "wrong.toml").write_text(text)
    assert main(["import", str(tmp_path / "wrong.toml"), "--out", str(tmp_path / "data")]) == ExitCode.DATA
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "run1.csv" in err[0] and "declared target forcing is not in the recording" in err[0]
    assert "best match in the recording: base period 60 s, 11 harmonics [3, 5, 7, 11, 17, 25, 37, 55, 83, 123, 151]" in err[0]
    assert not (tmp_path / "data").exists()
    # a run file whose metadata declare the wrong harmonics: analysis run refuses it in one
    # line instead of printing |H| of 1e15
    assert main(["import", str(d / "csv.toml"), "--out", str(tmp_path / "ok")]) == 0
    capsys.readouterr()
    from experiment.runfile import write_run

    src = read_run(_run_files(tmp_path / "ok" / "P07")[0])
    meta = json.loads(json.dumps(src.meta))
    meta["forcing"]["target"]["harmonics"] = [int(k) + 1 for k in ft.harmonics]
    bad = write_run(tmp_path / "bad.parquet", src.columns, meta)
    assert main(["run", str(bad)]) == ExitCode.DATA
    out = capsys.readouterr()
    err = out.err.strip().splitlines()
    assert len(err) == 1 and "bad.parquet" in err[0] and "base period 60 s" in err[0]
    assert "e+1" not in out.out


def test_time_jitter_refused_or_resampled(tmp_path, capsys):
    ft, fd = L.forcing()
    rng = np.random.default_rng(3)
    n = int((L.RUN_IN + L.T + 2) * L.FS)
    t = np.arange(n) / L.FS
    tj = t + rng.uniform(-4e-3, 4e-3, n)           # a 4 ms clock jitter: the samples are taken at tj
    ms_j = sum(a * np.sin(2 * np.pi * k / L.T * tj + p) for k, a, p in zip(ft.harmonics, ft.amplitudes, ft.phases))
    pd.DataFrame({"t": tj, "ft": ms_j, "x": 0.5 * ms_j, "u": 0.1 * ms_j}).to_csv(tmp_path / "r.csv", index=False)
    head = L.mapping_head() + '[time]\nname = "t"\n[columns]\nf_t = "ft"\nx = "x"\nu = "u"\n[forcing.target]\n' \
        + L.sine_table(ft) + '[[runs]]\nfile = "r.csv"\ncondition = "SI-t"\n'
    (tmp_path / "m.toml").write_text(head)
    assert main(["import", str(tmp_path / "m.toml"), "--out", str(tmp_path / "d")]) == ExitCode.DATA
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "r.csv" in err[0] and "time column jitter" in err[0]
    jit = float(err[0].split("time column jitter ")[1].split(" ms")[0])
    assert jit == pytest.approx(4.0, abs=0.05)     # measured: the largest of 3960 uniform ±4 ms
    assert "time.resample = true" in err[0] and "1.67 ms" in err[0]   # default: 0.1 sample
    (tmp_path / "m.toml").write_text(head.replace('name = "t"\n', 'name = "t"\nresample = true\n'))
    assert main(["import", str(tmp_path / "m.toml"), "--out", str(tmp_path / "d")]) == 0
    r = read_run(next((tmp_path / "d" / "P07").glob("*.parquet")))
    tm = r.meta["extra"]["import"]["time"]
    assert tm["resampled"] and tm["jitter_s"] == pytest.approx(jit * 1e-3, rel=1e-2)
    # linear interpolation onto the 60 Hz grid: error ≤ max|f''|·h²/8, h the largest
    # sample spacing (1/60 s + 8 ms), max|f''| ≤ Σ A_k ω_k²
    bound = float(np.sum(np.asarray(ft.amplitudes) * (2 * np.pi * np.asarray(ft.harmonics) / L.T) ** 2)) \
        * (1 / L.FS + 8e-3) ** 2 / 8 + 1e-12
    i = np.arange(r["f_t"].size)
    t0 = tj[0]
    ref = sum(a * np.sin(2 * np.pi * k / L.T * (t0 + i / L.FS) + p)
              for k, a, p in zip(ft.harmonics, ft.amplitudes, ft.phases))
    assert np.max(np.abs(r["f_t"] - ref)) <= bound


def test_npz_object_arrays_need_the_opt_in(lab, tmp_path, capsys):
    d = lab[0]
    text = (d / "npz.toml").read_text().replace("allow_pickle = true", "allow_pickle = false")
    (tmp_path / "n.toml").write_text(text.replace('file = "trials.npz"', f'file = "{d}/trials.npz"'))
    assert main(["import", str(tmp_path / "n.toml"), "--out", str(tmp_path / "d")]) == ExitCode.DATA
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "trials.npz" in err[0] and "allow_pickle = true" in err[0]
    assert "runs code from the file" in err[0]


def test_comment_lines_without_the_comment_key_say_what_to_set(lab, tmp_path, capsys):
    d = lab[0]
    text = (d / "csv.toml").read_text().replace('comment = "#"\n', "")
    (tmp_path / "c.toml").write_text(text.replace('file = "run', f'file = "{d}/run'))
    assert main(["import", str(tmp_path / "c.toml"), "--out", str(tmp_path / "d")]) == ExitCode.DATA
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run1.csv" in err[0] and 'format.comment = "#"' in err[0]


BAD = [
    ('fs = 60.0', 'fs = "60"', ["fs = '60'", "finite number"]),
    ('[format]\ncomment = "#"', '[format]\ncomment = "##"', ["format.comment = '##'", "one character"]),
    ('[format]\ncomment = "#"', '[format]\ncomment = "#"\ndelimiter = "|"', ["format.delimiter = '|'", "allowed"]),
    ('u = { name = "stick", shift = 2 }', 'u = { name = "stick", shift = 2.5 }', ["columns.u.shift = 2.5", "integer"]),
    ('u = { name = "stick", shift = 2 }', 'u = { name = "stick", sign = 2 }', ["columns.u.sign = 2", "1 or -1"]),
    ('u = { name = "stick", shift = 2 }', 'u = { name = "joy" }', ["run1.csv", "columns.u.name = 'joy'", "have time_ms"]),
    ('u = { name = "stick", shift = 2 }', 'u = { index = 9 }', ["run1.csv", "columns.u.index = 9", "5 columns"]),
    ('u = { name = "stick", shift = 2 }', 'w = { name = "stick" }', ["columns.w", "allowed signals"]),
    ('target_sign = -1', 'target_sign = 0', ["runs[1].target_sign = 0", "1 or -1"]),
    ('target_sign = -1', 'trials = "some"', ["runs[1].trials = 'some'", '"all"']),
    ('target_sign = -1', 'forcing = "nosuchset"', ["run2.csv", "forcing = 'nosuchset'", "shipped set"]),
    ('scale = 0.001', 'scale = 0.002', ["run1.csv", "time column runs at 30", "fs = 60 Hz"]),
    ('condition = "SI-td"\ntarget_sign', 'condition = "../x"\ntarget_sign', ["runs[1].condition = '../x'", "letters"]),
]


@pytest.mark.parametrize("old,new,fragments", BAD, ids=[b[2][0][:28] for b in BAD])
def test_bad_mappings_one_line(lab, tmp_path, capsys, old, new, fragments):
    d = lab[0]
    text = (d / "csv.toml").read_text()
    assert old in text
    (tmp_path / "bad.toml").write_text(text.replace(old, new, 1).replace('file = "run', f'file = "{d}/run'))
    assert main(["import", str(tmp_path / "bad.toml"), "--out", str(tmp_path / "d")]) == ExitCode.DATA
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for f in fragments:
        assert f in err[0], (f, err[0])
    assert not (tmp_path / "d").exists()


def test_headerless_semicolon_file_with_columns_by_index(lab, tmp_path, capsys):
    """No header row, ';' between values, columns by index: the same signals as the CSV."""
    d, ft, fd, trials = lab
    tr = trials[2]
    rows = [f"{a:.17g};{b:.17g};{c:.17g};{e:.17g}" for a, b, c, e in zip(tr.f_t, tr.x, tr.u, tr.f_d)]
    (tmp_path / "r.txt").write_text("\n".join(rows) + "\n")
    (tmp_path / "m.toml").write_text(L.mapping_head() + (
        '[format]\nheader = false\ndelimiter = ";"\n'
        '[columns]\nf_t = { index = 0 }\nx = { index = 1 }\nu = { index = 2 }\nf_d = { index = 3 }\n'
        '[forcing.target]\n') + L.sine_table(ft) + "[forcing.disturbance]\n" + L.sine_table(fd) +
        '[[runs]]\nfile = "r.txt"\ncondition = "SI-td"\n')
    assert main(["import", str(tmp_path / "m.toml"), "--out", str(tmp_path / "d")]) == 0
    w = _window(_run_files(tmp_path / "d" / "P07")[0])
    i0, n = int(L.RUN_IN * L.FS), int(L.T * L.FS)
    for s in ("f_t", "x", "u", "f_d"):
        np.testing.assert_array_equal(w[s], getattr(tr, s)[i0:i0 + n])     # 17 digits: exact


def test_forcing_per_condition_per_run_and_from_the_signal(tmp_path, capsys):
    """A shipped set named per condition (with a realisation per run), a forcing table of
    the mapping named per run, and a forcing read off the recorded signal."""
    from hoid.forcing import load_forcing

    f = load_forcing("bentinck2020")
    fs = 50.0
    t = np.arange(int((2.0 + f.base_period) * fs)) / fs
    ft2, fdist = f.target(2).signal(t), f.disturbance.signal(t)
    pd.DataFrame({"ft": ft2, "fd": fdist, "x": 0.5 * ft2, "u": 0.2 * ft2}).to_csv(tmp_path / "b.csv", index=False)
    own = L.forcing()[0]
    t2 = np.arange(int((L.RUN_IN + L.T) * L.FS)) / L.FS
    pd.DataFrame({"ft": own.signal(t2), "fd": 0 * t2, "x": 0 * t2, "u": 0 * t2}).to_csv(tmp_path / "o.csv", index=False)
    mapping = (f'subject = "P2"\nfs = {fs}\nrun_in = 2.0\nmeasurement = {f.base_period}\n'
               'plant = { kind = "SI", gain = 1.0 }\n'
               '[columns]\nf_t = "ft"\nf_d = "fd"\nx = "x"\nu = "u"\n'
               '[conditions.B]\nforcing = "bentinck2020"\n'
               '[[runs]]\nfile = "b.csv"\ncondition = "B"\nrealisation = 2\n')
    (tmp_path / "b.toml").write_text(mapping)
    assert main(["import", str(tmp_path / "b.toml"), "--out", str(tmp_path / "d")]) == 0
    meta = read_run(_run_files(tmp_path / "d" / "P2")[0]).meta
    assert meta["forcing"]["target"]["name"] == "bentinck2020:target"
    assert meta["forcing"]["target"]["realisation"] == 2
    np.testing.assert_allclose(meta["forcing"]["target"]["phase"], f.target(2).phases)
    assert meta["forcing"]["disturbance"]["harmonics"] == list(map(int, f.disturbance.harmonics))
    assert meta["extra"]["import"]["forcing_from"] == "bentinck2020"
    # a table of the mapping, named per run; and the same forcing read off the signal
    head = L.mapping_head("P3") + '[columns]\nf_t = "ft"\nx = "x"\nu = "u"\n'
    (tmp_path / "o.toml").write_text(
        head + "[forcing.sets.lab]\ntarget = { " + L.sine_table(own).strip().replace("\n", ", ") + " }\n"
        + "[forcing.target]\nfrom_signal = true\n"
        + '[[runs]]\nfile = "o.csv"\ncondition = "A"\nforcing = "lab"\n'
        + '[[runs]]\nfile = "o.csv"\ncondition = "A"\nrun_id = "again, from the signal"\n')
    # the second entry is the same file: a duplicate by checksum (one line), not imported twice
    assert main(["import", str(tmp_path / "o.toml"), "--out", str(tmp_path / "d")]) == 0
    assert "same source file checksum" in capsys.readouterr().err
    assert main(["import", str(tmp_path / "o.toml"), "--out", str(tmp_path / "e"), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "forcing lab: f_t ok" in out
    # from the signal alone
    (tmp_path / "s.toml").write_text(head + "[forcing.target]\nfrom_signal = true\n"
                                     + '[[runs]]\nfile = "o.csv"\ncondition = "A"\n')
    assert main(["import", str(tmp_path / "s.toml"), "--out", str(tmp_path / "s")]) == 0
    m = read_run(_run_files(tmp_path / "s" / "P3")[0]).meta["forcing"]["target"]
    assert m["harmonics"] == list(map(int, own.harmonics))
    # the window starts at run_in = 5 s: phases there are φ + ω·5 (sine form)
    w = 2 * np.pi * np.asarray(own.harmonics) / L.T
    ph = np.angle(np.exp(1j * (np.asarray(own.phases) + w * L.RUN_IN)))
    np.testing.assert_allclose(np.angle(np.exp(1j * np.asarray(m["phase"]))), ph, atol=1e-9)
    np.testing.assert_allclose(m["amplitude"], own.amplitudes, rtol=1e-9)
