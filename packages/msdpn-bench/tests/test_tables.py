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
