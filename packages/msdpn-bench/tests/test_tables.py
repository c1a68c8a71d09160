"""The comparison table in four formats: paper-style numbers, best values in bold."""

from __future__ import annotations

import csv
import io
import json

from msdpn_bench.metrics import DepthMetrics
from msdpn_bench.model_cost import format_count
from msdpn_bench.report.tables import ComparisonTable, ResultRow


def _row(inp: str, method: str, rmse: float, d1: float, params: int = 47_378_624) -> ResultRow:
    m = DepthMetrics(rmse, rmse / 5000, d1, 96.1, 98.0, 100, 2, "mm", "pixels")
    return ResultRow(inp, method, "2xRes-18", params, 30_049_000_000, (228, 304), m)


def test_format_like_the_paper() -> None:
    assert format_count(47_378_624) == "47.4M"
    assert format_count(63_566_144) == "63.6M"
    assert format_count(30.049e9) == "30.0G"
    assert format_count(42.76e9) == "42.8G"
    assert format_count(None) == "-"


def _table() -> ComparisonTable:
    return ComparisonTable([
        _row("ref-d", "msdpn", 491.0, 90.5),
        _row("proj-d", "liao", 640.0, 83.8, params=48_700_000),
        _row("proj-d", "msdpn", 496.0, 90.0),
    ], caption="synthetic, test split")


def test_markdown_groups_by_input_and_bolds_best() -> None:
    md = _table().to_markdown()
    lines = [line for line in md.splitlines() if line.startswith("| RGB")]
    assert [line.split("|")[1].strip() for line in lines] == ["RGB+proj-d", "RGB+proj-d", "RGB+ref-d"]
    assert "RMSE [mm]" in md
    assert "**491**" in md and "**90.5**" in md and "**47.4M**" in md
    assert "**640**" not in md
    # a tie bolds every row that has it; a column of equal values has no bold
    assert md.count("**47.4M**") == 2
    assert "**96.1**" not in md


def test_csv_has_raw_numbers_and_units() -> None:
    rows = list(csv.DictReader(io.StringIO(_table().to_csv())))
    assert rows[0]["method"] == "liao" and float(rows[2]["rmse"]) == 491.0
    assert {r["rmse_units"] for r in rows} == {"mm"}


def test_latex_is_booktabs_with_bold() -> None:
    tex = _table().to_latex()
    assert r"\toprule" in tex and r"\midrule" in tex and r"\bottomrule" in tex
    assert r"\textbf{491}" in tex and r"$\delta_{1}$ [\%]" in tex
    assert tex.count(r"\texttt{RGB+proj-d}") == 1


def test_json_rows() -> None:
    data = json.loads(_table().to_json())
    assert data["rmse_units"] == "mm"
    best = {r["method"] + r["input"]: r["best"] for r in data["rows"]}
    assert "RMSE [mm]" in best["msdpnref-d"]
    assert data["rows"][0]["metrics"]["delta_units"] == "%"


def test_opt_in_metrics_are_columns_when_every_row_has_them() -> None:
    import dataclasses

    from msdpn_bench.bands import BAND_NAMES, BandMetrics
    from msdpn_bench.edges import EdgeMetrics
    from msdpn_bench.kitti_dc import KittiDcMetrics

    def extra(row: ResultRow, line_rmse: float, acc: float) -> ResultRow:
        bands = {b: BandMetrics(line_rmse if b == "line" else 900.0, 0.1, 50, 2) for b in BAND_NAMES}
        return dataclasses.replace(row, metrics=dataclasses.replace(row.metrics, bands=bands,
                                                                    edges=EdgeMetrics(acc, 4.0, 2)))

    plain = _table()
    rows = [extra(r, rmse, acc) for r, rmse, acc in zip(plain.rows, (300.0, 250.0, 310.0), (2.5, 3.25, 3.0), strict=True)]
    table = ComparisonTable(rows, caption="with bands and edges")
    md = table.to_markdown()
    header = md.splitlines()[2]
    for name in ("RMSE far above [mm]", "RMSE near above [mm]", "RMSE line [mm]", "RMSE near below [mm]",
                 "RMSE far below [mm]", "ε_acc [px]", "ε_comp [px]"):
        assert f"| {name} |" in header + " |", name
    assert "**250**" in md and "**2.50**" in md and "KITTI" not in md  # best per column, as the paper's
    cells = [line.split("|") for line in md.splitlines() if line.startswith("| RGB")]
    assert [c[-3].strip() for c in cells] == ["**2.50**", "3.25", "3.00"]  # ε_acc, in row order
    csv_rows = list(csv.DictReader(io.StringIO(table.to_csv())))
    assert [float(r["rmse_line"]) for r in csv_rows] == [300.0, 250.0, 310.0] and csv_rows[0]["eps_comp"] == "4.0"
    tex = table.to_latex()
    assert r"$\varepsilon_{\mathrm{acc}}$ [px]" in tex and r"\begin{tabular}{lll" + "c" * 14 + "}" in tex
    assert json.loads(table.to_json())["rows"][0]["metrics"]["bands"]["line"]["rmse"] == 300.0
    # a row without them: no such columns (the groups are opt-in)
    assert "RMSE line" not in ComparisonTable([*rows[:2], plain.rows[2]]).to_markdown()
    # the benchmark's four, where evaluated (the kitti-dc protocol)
    dc = [dataclasses.replace(r, metrics=dataclasses.replace(r.metrics, kitti_dc=KittiDcMetrics(1200.0 + k, 400.0, 3.5, 1.5, 2)))
          for k, r in enumerate(plain.rows)]
    md = ComparisonTable(dc).to_markdown()
    for name in ("KITTI RMSE [mm]", "KITTI MAE [mm]", "KITTI iRMSE [1/km]", "KITTI iMAE [1/km]"):
        assert name in md
    assert "**1200.0**" in md and "3.50" in md
