"""The paper's claims, checked against this run's numbers.

Each check reads the rows an experiment produced and says whether they agree with one sentence
of the paper ("2 stages beat 1"), with the numbers it compared, so that a report is computed
from the results rather than written by hand. "Beats" means a lower RMSE, the paper's measure of
first resort; every verdict prints RMSE and delta_1 beside it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from msdpn_bench.metrics import DepthMetrics
from msdpn_bench.report.tables import ComparisonTable, ResultRow

if TYPE_CHECKING:
    from msdpn_bench.evaluate import EvalResult
    from msdpn_bench.experiments.sweep import SweepPoint

AGREES, DISAGREES, NOT_RUN = "agrees", "disagrees", "not run"


@dataclass(frozen=True)
class Claim:
    """One sentence of the paper and what this run says of it.

    Attributes:
        source: where the paper says it, e.g. ``"Table II"``.
        text: the claim, e.g. ``"2 stages beat 1"``.
        verdict: ``"agrees"``, ``"disagrees"`` or ``"not run"`` (a row it needs is missing).
        evidence: the numbers compared.
    """

    source: str
    text: str
    verdict: str
    evidence: str = ""


def _metrics(m: DepthMetrics) -> str:
    digits = 0 if m.units == "mm" else 3
    return f"RMSE {m.rmse:.{digits}f} {m.units}, δ1 {m.delta1:.1f}%"


def _beats(source: str, text: str, winner: tuple[str, DepthMetrics | None],
           loser: tuple[str, DepthMetrics | None], *, ties_win: bool = False) -> Claim:
    """``winner`` has the lower RMSE (or, with ``ties_win``, no higher one)."""
    (w_name, w), (l_name, lo) = winner, loser
    if w is None or lo is None:
        missing = ", ".join(name for name, m in (winner, loser) if m is None)
        return Claim(source, text, NOT_RUN, f"no row for {missing}")
    ok = w.rmse <= lo.rmse if ties_win else w.rmse < lo.rmse
    return Claim(source, text, AGREES if ok else DISAGREES,
                 f"{w_name}: {_metrics(w)}; {l_name}: {_metrics(lo)}")


def _row(rows: Sequence[ResultRow], **info: str) -> DepthMetrics | None:
    """The metrics of the row whose ``info`` (and input method, as ``input``) match."""
    for row in rows:
        fields = {**row.info, "input": row.input_method}
        if all(fields.get(k) == v for k, v in info.items()):
            return row.metrics
    return None


def loss_claims(table: ComparisonTable | None) -> list[Claim]:
    """Table I: L_r alone beats L_r + L_c for both inputs; with L_r + L_c, ref-d beats proj-d."""
    rows = table.rows if table is not None else []
    out = [_beats("Table I", f"L_r alone beats L_r + L_c with {m}", ("L_r", _row(rows, row=f"l1-{m}")),
                  ("L_r + L_c", _row(rows, row=f"liao-{m}"))) for m in ("proj-d", "ref-d")]
    out.append(_beats("Table I", "with L_r + L_c, ref-d beats proj-d", ("ref-d", _row(rows, row="liao-ref-d")),
                      ("proj-d", _row(rows, row="liao-proj-d"))))
    return out


def csfa_claims(table: ComparisonTable | None) -> list[Claim]:
    """Table II: stacking alone does not help; each part of CSFA does; more stages help."""
    rows = table.rows if table is not None else []

    def r(name: str) -> DepthMetrics | None:
        return _row(rows, row=name)

    return [
        _beats("Table II", "2 stages (with CSFA) beat 1", ("2 stages", r("2-conv")), ("1 stage", r("1"))),
        _beats("Table II", "stacking 2 stages without CSFA is no better than 1",
               ("1 stage", r("1")), ("2 stages, no CSFA", r("2-none")), ties_win=True),
        _beats("Table II", "CSFA's connection helps", ("connection", r("2-connection")), ("none", r("2-none"))),
        _beats("Table II", "CSFA's 1x1 convolutions help further", ("connection + conv", r("2-conv")),
               ("connection", r("2-connection"))),
        _beats("Table II", "4 stages beat 2", ("4 stages", r("4-conv")), ("2 stages", r("2-conv"))),
    ]


def compare_claims(table: ComparisonTable | None, source: str = "Table III") -> list[Claim]:
    """Table III / IV: MSDPN beats every other model with each input; the laser beats RGB alone;
    ref-d beats proj-d for MSDPN; MSDPN is the smallest of the paper's models."""
    rows = table.rows if table is not None else []
    out = []
    methods = list(dict.fromkeys(r.input_method for r in rows))
    for method in methods:
        for other in dict.fromkeys(r.info.get("model") for r in rows if r.input_method == method):
            if other in (None, "msdpn"):
                continue
            out.append(_beats(source, f"MSDPN beats {other} with {method}",
                              ("msdpn", _row(rows, model="msdpn", input=method)),
                              (other, _row(rows, model=other, input=method))))
    msdpn = [r for r in rows if r.info.get("model") == "msdpn"]
    if any(r.input_method == "rgb" for r in msdpn):
        for method in (m for m in methods if m != "rgb"):
            out.append(_beats(source, f"the laser ({method}) beats RGB alone",
                              (method, _row(rows, model="msdpn", input=method)),
                              ("RGB", _row(rows, model="msdpn", input="rgb"))))
    if {"proj-d", "ref-d"} <= set(methods):
        out.append(_beats(source, "ref-d beats proj-d (MSDPN)", ("ref-d", _row(rows, model="msdpn", input="ref-d")),
                          ("proj-d", _row(rows, model="msdpn", input="proj-d"))))
    sized = {r.info.get("model"): r for r in rows if r.params and r.info.get("model") in ("msdpn", "liao", "ma-karaman")}
    if "msdpn" in sized and len(sized) > 1:
        smallest = all(sized["msdpn"].params <= r.params and sized["msdpn"].macs <= r.macs for r in sized.values())
        sizes = ", ".join(f"{m}: {r.params / 1e6:.1f}M, {r.macs / 1e9:.1f}G" for m, r in sized.items())
        out.append(Claim(source, "MSDPN has the fewest params and FLOPs", AGREES if smallest else DISAGREES, sizes))
    return out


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
    out = []
    for deg, winner, loser in ((0.25, "ref-d", "proj-d"), (1.0, "proj-d", "ref-d")):
        out.append(_beats("Sec. V-A", f"{winner} beats {loser} at {deg:g} deg between beams",
                          (winner, by.get((winner, deg))), (loser, by.get((loser, deg)))))
    return out


def dates_claims(results: dict[str, EvalResult] | None) -> list[Claim]:
    """Fig. 6: on NCLT, ref-d beats proj-d on every test date."""
    by = {r.input_method: r for r in (results or {}).values()}
    if not {"proj-d", "ref-d"} <= set(by):
        return [Claim("Fig. 6", "ref-d beats proj-d on every test date", NOT_RUN, "needs proj-d and ref-d runs")]
    ref, proj = by["ref-d"].by_sequence, by["proj-d"].by_sequence
    dates = sorted(ref.keys() & proj.keys())
    wins = [d for d in dates if ref[d].rmse < proj[d].rmse]
    evidence = "; ".join(f"{d}: ref-d {ref[d].rmse:.3g}, proj-d {proj[d].rmse:.3g} {ref[d].units}" for d in dates)
    return [Claim("Fig. 6", "ref-d beats proj-d on every test date",
                  AGREES if dates and len(wins) == len(dates) else DISAGREES, evidence)]


def format_claims(claims: Sequence[Claim]) -> str:
    """A Markdown table of the claims and their verdicts."""
    marks = {AGREES: "✓ agrees", DISAGREES: "✗ disagrees", NOT_RUN: "– not run"}
    lines = ["| where | the paper says | this run | the numbers |", "|---|---|---|---|"]
    lines += [f"| {c.source} | {c.text} | {marks[c.verdict]} | {c.evidence} |" for c in claims]
    agreed = sum(c.verdict == AGREES for c in claims)
    checked = sum(c.verdict != NOT_RUN for c in claims)
    return "\n".join(lines) + f"\n\n{agreed} of {checked} claims checked agree with the paper.\n"
