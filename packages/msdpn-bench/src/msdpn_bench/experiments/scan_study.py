"""The paper's scan study (Fig. 5): proj-d against ref-d as the 2D scan gets sparser, by random
beam dropout and by a sensor's angular resolution (the paper's advice on which encoding suits
which LiDAR, Sec. V-A), with the options of :mod:`~msdpn_bench.experiments.sweep` at their defaults."""

from __future__ import annotations

import math
from collections.abc import Sequence

from msdpn_data.handle import DatasetHandle

from msdpn_bench.experiments import registry
from msdpn_bench.experiments.registry import Context
from msdpn_bench.experiments.sweep import (
    DEFAULT_KEEP_RATIOS,
    DEFAULT_RESOLUTIONS,
    Degradation,
    Mode,
    Sweep,
    SweepError,
    check_decimation,
)
from msdpn_bench.report.claims import Claim, all_of, beats, not_run
from msdpn_bench.report.plots import BRIDGED_CAPTION
from msdpn_bench.report.points import SweepPoint

#: The paper's two sentences on Fig. 5 (Sec. V-A), and the reading the claims take: the second
#: sentence and the paper's conclusion (ref-d for dense LiDARs, proj-d for sparse ones) fix the
#: first's "over 50% of scan dropout" as "with over 50% of the beams" (docs/reproducing.md).
FIG5_SENTENCES = ("the ref-d outperforms proj-d with over 50% of scan dropout",
                  "proj-d has a tendency to outperform ref-d as the sample size decreases under 50%")


def dropout_claims(points: Sequence[SweepPoint] | None) -> list[Claim]:
    """Fig. 5, read as :data:`FIG5_SENTENCES` says: ref-d beats proj-d with 50% of the beams or
    more; proj-d beats ref-d below 50%; for each reading of ref-d (bridged, not bridged)."""
    points = points or []
    proj = {p.keep_ratio: p.metrics for p in points if p.input_method == "proj-d"}
    out = []
    for reading in ("bridged", "not bridged"):
        ref = {p.keep_ratio: p.metrics for p in points if p.input_method == "ref-d" and
               (p.bridge is None or p.bridge == (reading == "bridged"))}
        for dense, text in ((True, "ref-d beats proj-d with 50% of the beams or more"),
                            (False, "proj-d beats ref-d below 50% of the beams")):
            ratios = sorted(k for k in proj.keys() & ref.keys() if (k >= 0.5) == dense)
            if not ratios:
                why = "no dropout study" if not points else "no keep ratio in range"
                out.append(not_run("Fig. 5", f"{text} (ref-d {reading})", why))
                continue
            # every keep ratio in range must agree; one that is within seed spread makes the claim so
            each = [beats("Fig. 5", text, ("ref-d", ref[k]), ("proj-d", proj[k])) if dense else
                    beats("Fig. 5", text, ("proj-d", proj[k]), ("ref-d", ref[k])) for k in ratios]
            evidence = "; ".join(f"{100 * k:g}%: ref-d {ref[k].rmse:.4g}, proj-d {proj[k].rmse:.4g} {proj[k].units}"
                                 for k in ratios)
            out.append(all_of("Fig. 5", f"{text} (ref-d {reading})", each, evidence))
    return out


def resolution_claims(points: Sequence[SweepPoint] | None, laser_deg: float | None = None) -> list[Claim]:
    """The paper's conclusion: ref-d for 0.25-deg LiDARs, proj-d for 1.0-deg ones. Decimation
    keeps every k-th beam, k = round(resolution / the laser's, ``laser_deg``): on a laser coarser
    than a resolution (k = 0) it cannot be run; on one about as fine (k = 1, e.g. a 0.25-deg
    Hokuyo at 0.25 deg) it keeps every beam, and the comparison is Table III's ref-d against
    proj-d rather than a claim of its own."""
    by = {(p.input_method, p.decimate_deg): p.metrics for p in points or []}
    out = []
    for deg, winner, loser in ((0.25, "ref-d", "proj-d"), (1.0, "proj-d", "ref-d")):
        text = f"{winner} beats {loser} at {deg:g} deg between beams"
        k = None if laser_deg is None else round(deg / laser_deg)
        if k == 0:
            out.append(not_run("Sec. V-A", text, f"this laser's beams are {laser_deg:.3g} deg apart, coarser than {deg:g}"))
        elif k == 1:
            out.append(not_run("Sec. V-A", text, f"this laser's beams are {laser_deg:.3g} deg apart: decimating to "
                                                 f"{deg:g} deg keeps every beam, which is Table III's ref-d against proj-d"))
        elif not points:
            out.append(not_run("Sec. V-A", text, "no resolution study"))
        else:
            out.append(beats("Sec. V-A", text, (winner, by.get((winner, deg))), (loser, by.get((loser, deg)))))
    return out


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
        heading: the section's heading.
    """

    protocols = ("indoor",)

    def __init__(self, mode: Mode, name: str, label: str, order: int, heading: str) -> None:
        super().__init__(mode, DEFAULT_KEEP_RATIOS if mode == "dropout" else DEFAULT_RESOLUTIONS)
        self.name, self.label, self.order, self.heading = name, label, order, heading

    def applies(self, ctx: Context) -> bool:
        return super().applies(ctx) and bool(self.points_for(ctx))

    def why_not(self, ctx: Context) -> str:
        if ctx.protocol.name in self.protocols:
            return "this laser is coarser than every resolution of the study"
        return super().why_not(ctx)

    def points_for(self, ctx: Context) -> list[Degradation]:
        if self.mode == "dropout":
            return self.points
        return [Degradation(1.0, deg) for deg in usable_resolutions(ctx.dataset)]

    def claims(self, ctx: Context, value: list[SweepPoint] | None) -> list[Claim]:
        if self.mode == "dropout":
            return dropout_claims(value)
        return resolution_claims(value, laser_resolution(ctx.dataset))

    def section(self, ctx: Context, value: list[SweepPoint]) -> str:
        said = ""
        if self.mode == "dropout":
            first, second = FIG5_SENTENCES
            said = (f"The paper (Sec. V-A): \"{first}\", and \"{second}\". Read together, and with its "
                    "conclusion (ref-d for dense LiDARs, proj-d for sparse ones), the first means with over 50% "
                    "of the beams kept; the claims below take that reading.\n\n")
        across = "the beams kept" if self.mode == "dropout" else "the sensor resolution"
        caption = f"\n{BRIDGED_CAPTION}\n" if self.mode == "dropout" else ""
        return (f"## {self.heading}\n\n{said}![RMSE against {across}]({self.mode}_rmse.png) "
                f"![δ1 against {across}]({self.mode}_delta1.png)\n{caption}")


def laser_resolution(dataset: DatasetHandle) -> float:
    """Degrees between the beams of the dataset's laser (its first frame's scan; the coarsest
    of its sequences)."""
    store = dataset.store
    steps = []
    for sequence in store.sequences:
        first = store.indices(sequence=sequence)
        if first.size:
            steps.append(abs(math.degrees(store.read(int(first[0]), ("scan",))["scan"].angle_increment)))
    return max(steps)


registry.register(ScanStudy("dropout", "dropout", "Fig. 5", 40, "Fig. 5: the scan study"))
registry.register(ScanStudy("resolution", "resolution", "Fig. 5 (resolution)", 50, "Fig. 5 by sensor resolution"))
