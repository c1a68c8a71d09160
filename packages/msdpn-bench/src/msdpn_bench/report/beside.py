"""Our rows beside the paper's: what ``report.md`` shows under each of our tables."""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Mapping
from typing import Any

from msdpn_bench.paper import PaperRow
from msdpn_bench.report.tables import ComparisonTable, ResultRow


def beside_the_paper(table: ComparisonTable, reported: Mapping[Any, PaperRow], key: Callable[[ResultRow], Any],
                     units: str, paper_units: str, *, quoted: Collection[Any] = (),
                     differs: Callable[[ResultRow], str] = lambda row: "") -> str:
    """A Markdown table: per row of ``table``, RMSE (each in its own unit), REL and delta_1, ours
    and the paper's (``reported[key(row)]``; ``-`` where the paper has no such row), and a note:
    a paper row the paper quoted from another paper (``quoted`` keys) rather than trained, or
    how our network differs from the paper's (``differs(row)``)."""
    ours, theirs = (0 if u == "mm" else 3 for u in (units, paper_units))
    lines = ["Beside the paper:", "",
             f"| row | RMSE paper [{paper_units}] | RMSE ours [{units}] | REL paper | REL ours | δ1 paper [%] | "
             "δ1 ours [%] | note |",
             "|---|---:|---:|---:|---:|---:|---:|---|"]
    for row in table.rows:
        p, m = reported.get(key(row)), row.metrics
        notes = [n for n in ("the paper quotes this row from another paper (not trained)" if key(row) in quoted
                             else "", differs(row) if p else "") if n]
        lines.append(f"| {row.method} {row.input_method} | {_num(p and p.rmse, theirs)} | {_num(m.rmse, ours)} | "
                     f"{_num(p and p.rel, 3)} | {_num(m.rel, 3)} | {_num(p and p.delta1, 1)} | {_num(m.delta1, 1)} "
                     f"| {'; '.join(notes)} |")
    return "\n".join(lines) + "\n"


def _num(value: float | None, digits: int) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:.{digits}f}"
