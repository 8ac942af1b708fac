"""Command lines: ``python -m hoid identify`` and ``python -m hoid bench nm``."""

import json
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from hoid.__main__ import main as hoid_main
from hoid.nm.scenarios import noiseless_data, reference_case


@pytest.fixture(scope="module")
def parquet(tmp_path_factory):
    path = tmp_path_factory.mktemp("nm") / "di.parquet"
    noiseless_data("DI").to_parquet(path)
    return path


def test_identify_json(parquet, capsys):
    rc = hoid_main(["identify", str(parquet), "--methods", "U2_td,U1_t", "--starts", "4", "--seed", "3",
                    "--polish", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["method"] for r in out["results"]] == ["U2_td", "U1_t"]
    names = reference_case("DI")[1].names
    est = np.array([out["results"][0]["params"][n] for n in names])
    # noiseless data: the polished U2_td optimum is the truth (tolerance as in test_nm_methods)
    np.testing.assert_allclose(est, reference_case("DI")[2], rtol=1e-3)
    assert out["results"][0]["seed"] == 3 and out["results"][0]["extra"]["starts"] == 4


def test_identify_text_and_all(parquet, capsys):
    rc = hoid_main(["identify", str(parquet), "--methods", "all", "--starts", "2", "--no-polish"])
    assert rc == 0
    text = capsys.readouterr().out
    for m in ("CLDF_t", "CLDF_td", "OLDF", "U1_t", "U2_td", "U1_n", "U2_n"):
        assert f"{m}: cost" in text
    assert "omega_nms" in text and "rad/s" in text


def test_identify_errors(parquet, tmp_path, capsys):
    assert hoid_main(["identify", str(parquet), "--methods", "U7"]) == 2
    err = capsys.readouterr().err  # the registry lists the families in the order they loaded
    assert "unknown identification method 'U7'; valid methods:" in err and "CLDF_t" in err
    assert hoid_main(["identify", str(tmp_path / "missing.parquet")]) == 3  # ExitCode.DATA
    assert "no such frequency-data file" in capsys.readouterr().err
    # a NaN written into the file is refused with the file named
    table = pq.read_table(parquet)
    col = table.column("u_re").to_numpy().copy()
    col[3] = np.nan
    bad = tmp_path / "nan.parquet"
    pq.write_table(table.set_column(table.column_names.index("u_re"), "u_re", pa.array(col)), bad)
    assert hoid_main(["identify", str(bad), "--methods", "U1_t"]) == 3
    err = capsys.readouterr().err
    assert "nan.parquet" in err and "NaN" in err
    # single-forcing data named with a two-forcing method
    single = tmp_path / "si.parquet"
    noiseless_data("SI", disturbance=False).to_parquet(single)
    assert hoid_main(["identify", str(single), "--methods", "U2_td", "--starts", "2"]) == 3
    assert "needs data with a disturbance" in capsys.readouterr().err


def test_bench_json_keys():
    # a real subprocess run of the benchmark command, tiny: 3 starts, 1 repeat
    p = subprocess.run([sys.executable, "-m", "hoid", "bench", "nm", "--methods", "U1_t", "--starts", "3",
                        "--repeats", "1", "--json"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    for k in ("method", "plant", "starts", "reference_s", "fast_s", "speedup", "reference_best_cost",
              "fast_best_cost"):
        assert k in out
    assert out["method"] == "U1_t" and out["plant"] == "DI" and out["starts"] == 3
    # noiseless data: both reach the optimum (normalised costs agree to 1e-8)
    assert abs(out["reference_best_cost"] - out["fast_best_cost"]) < 1e-8
