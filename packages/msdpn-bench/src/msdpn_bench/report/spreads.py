"""The seed spreads measured for the docs: what a one-seed difference is held against.

One seed is not a verdict: two seeds of the same row can differ by more than two rows do. So a
one-seed claim (:func:`~msdpn_bench.report.claims.held_against`) is within seed spread when its
difference is smaller than the spread measured for its dataset, preset and budget, the largest
change of one row's metric between seeds there. Each figure comes from a file under
``docs/results/``, which names the runs.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass


@dataclass(frozen=True)
class Spread:
    """How far one row moved between seeds, in a measurement.

    Attributes:
        values: metric (``"rmse"``, ``"delta1"``) -> the largest change between seeds, in
            ``units`` for RMSE, percentage points for the deltas.
        units: the RMSE's unit (``"mm"``, ``"m"``).
        source: the measurement, as a verdict names it.
    """

    values: Mapping[str, float]
    units: str
    source: str

    def unit_of(self, metric: str) -> str:
        """The unit of ``metric``'s spread: :attr:`units` for RMSE, ``"%"`` for the deltas."""
        return self.units if metric == "rmse" else "%"


_CURVES = ("Table II's 1 and 2-conv rows, seeds 0 and 1, at budget {b:g}x "
           "(docs/results/learning-curves/ablation-csfa-seeds-curves.json, 2-core AMD EPYC, 2026-12-24)")

#: ``(dataset, preset, budget)`` -> the spread measured there. The learning curves of
#: docs/reproducing.md: ref-d, L_r, 72x96, fp32; 1 stage moved by 77 / 75 / 21 mm and 1.2 / 0.2
#: / 1.9 points of δ1, 2-conv by 13 / 2 / 3 mm and 0.8 / 0.5 / 2.1 points.
MEASURED: dict[tuple[str, str, float], Spread] = {
    ("synthetic", "quick", b): Spread({"rmse": rmse, "delta1": delta1}, "mm", _CURVES.format(b=b))
    for b, rmse, delta1 in ((1.0, 77.2, 1.18), (4.0, 75.2, 0.45), (10.0, 21.3, 2.09))
}


def measured_spread(dataset: str, preset: str, budget: float | None) -> Spread | None:
    """The spread measured for ``dataset`` (its name), ``preset`` and ``budget`` (``None``: the
    preset's own run, without budgets), or ``None`` where none was measured."""
    return None if budget is None else MEASURED.get((dataset, preset, float(budget)))
