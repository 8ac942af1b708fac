"""docs/reproduction.md is regenerated block by block from study rows, and the findings
quote each thesis number with the statistic the thesis names (known answers on
hand-made tables)."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

from hoid.errors import HoidError
from hoid.studies.page import BEGIN, END, update_page
from hoid.studies.report import about, findings, findings_table, holds_text

PAGE = Path(__file__).resolve().parents[2] / "docs" / "reproduction.md"


def _ms(values: dict) -> pd.DataFrame:
    """A method summary: ``values[(plant, nr, method)] = {column: value}``."""
    rows = []
    for (plant, nr, m), cols in values.items():
        base = {"mae_median": 1.0, "mae_mean": 1.0, "mae_max": 1.0, "eps_ol_mean": 1.0, "eps_cl_mean": 1.0,
                "vaf_mean": 90.0, "cost_median": 1.0}
        rows.append({"plant": plant, "noise_ratio": nr, "method": m, **base, **cols})
    return pd.DataFrame(rows)


def _row(rows, start):
    (r,) = [r for r in rows if r["finding"].startswith(start)]
    return r


def test_paper2_findings_name_the_thesis_statistic_and_test_it_as_written():
    v = {}
    for p in ("SI", "DI"):
        for nr in (0.0, 0.25, 0.5, 0.75):
            for m in ("SSID", "CLDF_t", "OLDF", "U2_td"):
                v[(p, nr, m)] = {}
    for p in ("SI", "DI"):
        for m in ("SSID", "CLDF_t"):
            v[(p, 0.75, m)] = {"mae_mean": 45.0}
    v[("SI", 0.75, "U2_td")] = {"mae_mean": 11.0, "mae_max": 14.0}
    v[("DI", 0.75, "U2_td")] = {"mae_mean": 21.0, "mae_max": 33.0}
    v[("SI", 0.75, "OLDF")] = {"mae_mean": 50.0}
    v[("DI", 0.75, "OLDF")] = {"mae_mean": 30.0}
    # SSID on DI: medians below 50 %, means above at NR 0.25 and 0.5 (Paper II Fig. 6 names no statistic)
    for nr, med, mean in ((0.25, 48, 51), (0.5, 48, 55), (0.75, 32, 41)):
        v[("DI", nr, "SSID")] = {"mae_median": med, "mae_mean": mean}
    v[("DI", 0.0, "SSID")] = {"mae_median": 20.9}
    v[("DI", 0.0, "CLDF_t")] = {"mae_median": 0.1}
    v[("SI", 0.25, "U2_td")] = {"mae_median": 4.0, "mae_mean": 5.5}
    for p in ("SI", "DI"):  # OLDF and U2_td mean eps_OL: OLDF above 20 on DI
        for nr in (0.25, 0.5, 0.75):
            v[(p, nr, "OLDF")] = dict(v[(p, nr, "OLDF")], eps_ol_mean=25.0 if p == "SI" else 90.0, eps_cl_mean=3.0)
            v[(p, nr, "U2_td")] = dict(v[(p, nr, "U2_td")], eps_ol_mean=5.0)
    rows = findings("paper2", {"methods": _ms(v)})
    r = _row(rows, "U2_td has the lowest mean MAE")
    assert r["statistic"].startswith("mean") and r["holds"] is True
    r = _row(rows, "U2_td 'shows the lowest mean error of around 10%")
    assert r["statistic"] == "mean" and r["holds"] == "SI yes; DI no"  # 11 and 21 against 5-15 %
    assert _row(rows, "U2_td: 'all MAEs lie within 20%'")["holds"] == "SI yes; DI no"
    r = _row(rows, "SSID, DI: 'MAEs of over 50%")
    assert r["statistic"].startswith("none named")
    assert r["holds"] == "with medians at NR none; with means at NR 0.25, 0.5"
    assert _row(rows, "SSID, noiseless DI")["holds"] is True and _row(rows, "CLDF_t, noiseless DI")["holds"] is False
    # Sec. VI: realistic NR is the experiment's (SI 0.25); median 4.0 < 5 but mean 5.5 is not
    r = _row(rows, "U2_td: 'MAE of less than 10% for DI")
    assert r["statistic"] == "none named" and "SI (median yes; mean no)" in r["holds"]
    r = _row(rows, "ε_OL (Eq. 13), OLDF and U2_td")
    assert r["statistic"].startswith("mean") and r["holds"] == "U2_td yes; OLDF no"
    # the experiment's VAFs are not compared with simulation VAFs
    r = _row(rows, "VAF 'about 95% for SI and 75% for DI'")
    assert r["holds"] is None and "experiment" in r["statistic"]
    table = findings_table(rows)
    assert table.splitlines()[0] == "| finding (thesis) | thesis | statistic the thesis names | ours | agrees? |"
    assert "| **no** |" in table  # CLDF_t noiseless


def test_paper1_findings_check_both_realistic_ratios_and_the_d12_statement():
    v = {}
    for d in (5, 10, 12):
        for p in ("SI", "DI"):
            for nr in (0.0, 0.25, 0.5, 0.75):
                v[(p, nr, f"SSID_d{d:02d}")] = {"mae_median": 30.0}
    v[("SI", 0.25, "SSID_d12")] = {"mae_median": 14.0}   # NR 0.25 below 20 % at d = 12, NR 0.5 not
    v[("SI", 0.25, "SSID_d10")] = {"mae_median": 17.0}
    v[("DI", 0.0, "SSID_d12")] = {"mae_median": 111.0}   # noiseless worse than the noisy medians at 12 ...
    v[("DI", 0.0, "SSID_d10")] = {"mae_median": 13.7}    # ... and better at 10: the reverse of the thesis
    rows = findings("paper1", {"methods": _ms(v)})
    r = _row(rows, "SI: 'a predicted MAE of less than 20 %")
    assert r["holds"] == "NR 0.25 at d = 12 yes; NR 0.5 at d = 12 no"
    assert "NR 0.25: < 20 % at d = 10, 12" in r["ours"] and "NR 0.5: < 20 % at d = none" in r["ours"]
    r = _row(rows, "DI: 'Only at d_CP = 12")
    assert r["holds"] is False and "at d = 10" in r["ours"] and r["statistic"].startswith("median")
    assert _row(rows, "DI: 'values of over 100 %")["holds"] is True


def test_holds_and_about():
    assert holds_text({"SI": True, "DI": True}) is True and holds_text({"SI": False, "DI": False}) is False
    assert holds_text({"SI": True, "DI": None}) == "SI yes" and holds_text({"SI": None}) is None
    assert about(15, 10) and about(5, 10) and not about(4.9, 10) and not about(15.1, 10)
    assert not about(float("nan"), 10)


def test_update_page_replaces_only_its_block(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(f"intro\n{BEGIN.format('paper2')}\nold\n{END.format('paper2')}\n"
                    f"{BEGIN.format('paper2-x')}\nkeep\n{END.format('paper2-x')}\nend\n", encoding="utf-8")
    update_page(page, "paper2", "new table\n")
    text = page.read_text(encoding="utf-8")
    assert text == (f"intro\n{BEGIN.format('paper2')}\nnew table\n{END.format('paper2')}\n"
                    f"{BEGIN.format('paper2-x')}\nkeep\n{END.format('paper2-x')}\nend\n")
    with pytest.raises(HoidError, match=r"no generated block 'paper3'.*blocks there: paper2, paper2-x"):
        update_page(page, "paper3", "x")
    with pytest.raises(HoidError, match="cannot read it"):
        update_page(tmp_path / "none.md", "paper2", "x")


def test_the_reproduction_page_names_a_block_for_every_command():
    text = PAGE.read_text(encoding="utf-8")
    begins = re.findall(r"<!-- BEGIN generated: (\S+) -->", text)
    ends = re.findall(r"<!-- END generated: (\S+) -->", text)
    assert begins == ends and len(set(begins)) == len(begins)
    assert set(begins) == {"paper2", "paper2-plant_input", "paper1", "umethods", "forcing"}
    cmds = re.findall(r"`(python -m hoid study [^`]*--page docs/reproduction\.md[^`]*)`", text)
    named = set()
    for c in cmds:
        m = re.search(r"--page-block (\S+)", c)
        named.add(m.group(1) if m else c.split()[4])
    assert named == set(begins)


def test_cli_writes_its_block_of_the_page(tmp_path):
    from hoid.studies.cli import main

    page = tmp_path / "page.md"
    page.write_text(f"# page\n{BEGIN.format('umethods')}\nOLD-BLOCK\n{END.format('umethods')}\n", encoding="utf-8")
    out = tmp_path / "um"
    argv = ["umethods", "--quick", "--plants", "SI", "--noise-ratios", "0.5", "--realisations", "1",
            "--methods", "U1_t,U2_td", "--fold-fits", "none", "--workers", "1", "--no-processes", "--quiet",
            "--no-warmup", "--out", str(out), "--page", str(page)]
    assert main(argv) == 0
    text = page.read_text(encoding="utf-8")
    assert "OLD-BLOCK" not in text and "Realisations per noisy cell: 1." in text
    assert "**Good fits and measured coverage" in text and "| SI | U2_td | 1 |" in text
    assert text == "# page\n" + BEGIN.format("umethods") + "\n" + \
        (out / "reproduction.md").read_text(encoding="utf-8").split("\n", 2)[2].rstrip("\n") + \
        "\n" + END.format("umethods") + "\n"
    # a block the page lacks: a usage error (exit status 2), the page unchanged
    assert main(argv[:-1] + [str(page), "--page-block", "nope", "--report-only"]) == 2
    assert page.read_text(encoding="utf-8") == text
