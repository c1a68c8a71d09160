"""The paper's scan study (Fig. 5): proj-d against ref-d as the 2D scan gets sparser, by random
beam dropout and by a sensor's angular resolution (the paper's advice on which encoding suits
which LiDAR, Sec. V-A), with the options of :mod:`~msdpn_bench.experiments.sweep` at their defaults."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from msdpn_data.handle import DatasetHandle

from msdpn_bench import paper
from msdpn_bench.experiments import registry
from msdpn_bench.experiments.registry import Context, Outcome
from msdpn_bench.experiments.sweep import (
    DEFAULT_KEEP_RATIOS,
    DEFAULT_RESOLUTIONS,
    Degradation,
    Mode,
    Sweep,
    SweepError,
    check_decimation,
)
from msdpn_bench.report.claims import AGREES, DISAGREES, NOT_RUN, Claim, beats
from msdpn_bench.report.points import SweepPoint


def dropout_claims(points: Sequence[SweepPoint] | None) -> list[Claim]:
    """Fig. 5: ref-d beats proj-d with 50% of the beams or more; proj-d wins below 50%; for each
    reading of ref-d (bridged, not bridged)."""
    if not points:
        return [Claim("Fig. 5", "ref-d beats proj-d with dense scans", NOT_RUN, "no dropout study")]
    proj = {p.keep_ratio: p.metrics for p in points if p.input_method == "proj-d"}
    out = []
    for reading in ("bridged", "not bridged"):
        ref = {p.keep_ratio: p.metrics for p in points if p.input_method == "ref-d" and
               (p.bridge is None or p.bridge == (reading == "bridged"))}
        for dense, text in ((True, "ref-d beats proj-d with 50% of the beams or more"),
                            (False, "proj-d beats ref-d below 50% of the beams")):
            ratios = sorted(k for k in proj.keys() & ref.keys() if (k >= 0.5) == dense)
            if not ratios:
                out.append(Claim("Fig. 5", f"{text} (ref-d {reading})", NOT_RUN, "no keep ratio in range"))
                continue
            wins = [k for k in ratios if (ref[k].rmse < proj[k].rmse) == dense]
            evidence = "; ".join(f"{100 * k:g}%: ref-d {ref[k].rmse:.4g}, proj-d {proj[k].rmse:.4g} {proj[k].units}"
                                 for k in ratios)
            out.append(Claim("Fig. 5", f"{text} (ref-d {reading})",
                             AGREES if len(wins) == len(ratios) else DISAGREES, evidence))
    return out


def resolution_claims(points: Sequence[SweepPoint] | None) -> list[Claim]:
    """The paper's conclusion: ref-d for 0.25-deg LiDARs, proj-d for 1.0-deg ones."""
    if not points:
        return [Claim("Sec. V-A", "ref-d suits 0.25-deg LiDARs, proj-d 1.0-deg ones", NOT_RUN, "no resolution study")]
    by = {(p.input_method, p.decimate_deg): p.metrics for p in points}
    return [beats("Sec. V-A", f"{winner} beats {loser} at {deg:g} deg between beams",
                  (winner, by.get((winner, deg))), (loser, by.get((loser, deg))))
            for deg, winner, loser in ((0.25, "ref-d", "proj-d"), (1.0, "proj-d", "ref-d"))]


def usable_resolutions(dataset: DatasetHandle) -> list[float]:
    """The default resolutions that the dataset's laser is fine enough to be decimated to."""
    usable = []
    for deg in DEFAULT_RESOLUTIONS:
        try:
            check_decimation(dataset, math.radians(deg), "--resolutions")
        except SweepError:
            continue
        usable.append(deg)
    return usable


class ScanStudy(Sweep):
    """A sweep at the paper's points, with the paper's claims and its section of ``report.md``:
    random dropout at the default keep ratios, or decimation to each default resolution that the
    dataset's laser allows.

    Args:
        mode: ``"dropout"`` or ``"resolution"``.
        name: the experiment's id.
        label: what the paper calls it.
        order: where ``reproduce`` runs it.
        claims_of: the claims, checked on the sweep's points.
        heading: the section's heading.
    """

    protocols = ("indoor",)

    def __init__(self, mode: Mode, name: str, label: str, order: int,
                 claims_of: Callable[[Sequence[SweepPoint] | None], list[Claim]], heading: str) -> None:
        super().__init__(mode, DEFAULT_KEEP_RATIOS if mode == "dropout" else DEFAULT_RESOLUTIONS)
        self.name, self.label, self.order, self.claims_of, self.heading = name, label, order, claims_of, heading

    def applies(self, ctx: Context) -> bool:
        return super().applies(ctx) and bool(self.points_for(ctx))

    def points_for(self, ctx: Context) -> list[Degradation]:
        if self.mode == "dropout":
            return self.points
        return [Degradation(1.0, deg) for deg in usable_resolutions(ctx.dataset)]

    def claims(self, ctx: Context, outcome: Outcome) -> list[Claim]:
        return self.claims_of(outcome.value)

    def section(self, ctx: Context, outcome: Outcome) -> str:
        said = f"The paper: {paper.FIGURE_CLAIMS['fig5']}.\n\n" if self.mode == "dropout" else ""
        across = "the beams kept" if self.mode == "dropout" else "the sensor resolution"
        return (f"## {self.heading}\n\n{said}![RMSE against {across}]({self.mode}_rmse.png) "
                f"![δ1 against {across}]({self.mode}_delta1.png)\n")


registry.register(ScanStudy("dropout", "dropout", "Fig. 5", 40, dropout_claims, "Fig. 5: the scan study"))
registry.register(ScanStudy("resolution", "resolution", "Fig. 5 (resolution)", 50, resolution_claims,
                            "Fig. 5 by sensor resolution"))
