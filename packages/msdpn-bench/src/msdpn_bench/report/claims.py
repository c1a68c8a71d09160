"""Checking the paper's claims against a run's numbers: the verdicts and how they are shown.

Each experiment (:mod:`msdpn_bench.experiments`) says which sentences of the paper its numbers
check ("2 stages beat 1") with :func:`beats`, so that a report is computed from the results
rather than written by hand. "Beats" means a lower RMSE, the paper's measure of first resort;
every verdict prints RMSE and delta_1 beside it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from msdpn_bench.metrics import DepthMetrics
from msdpn_bench.report.tables import ResultRow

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


def metrics_text(m: DepthMetrics) -> str:
    """``"RMSE 491 mm, δ1 90.5%"``: what a verdict shows of a row."""
    digits = 0 if m.units == "mm" else 3
    return f"RMSE {m.rmse:.{digits}f} {m.units}, δ1 {m.delta1:.1f}%"


def beats(source: str, text: str, winner: tuple[str, DepthMetrics | None],
          loser: tuple[str, DepthMetrics | None], *, ties_win: bool = False) -> Claim:
    """The claim that ``winner`` has the lower RMSE (or, with ``ties_win``, no higher one);
    each is ``(name, metrics or None when the row was not run)``."""
    (w_name, w), (l_name, lo) = winner, loser
    if w is None or lo is None:
        missing = ", ".join(name for name, m in (winner, loser) if m is None)
        return Claim(source, text, NOT_RUN, f"no row for {missing}")
    ok = w.rmse <= lo.rmse if ties_win else w.rmse < lo.rmse
    return Claim(source, text, AGREES if ok else DISAGREES,
                 f"{w_name}: {metrics_text(w)}; {l_name}: {metrics_text(lo)}")


def row_metrics(rows: Sequence[ResultRow], **info: str) -> DepthMetrics | None:
    """The metrics of the row whose ``info`` (and input method, as ``input``) match."""
    for row in rows:
        fields = {**row.info, "input": row.input_method}
        if all(fields.get(k) == v for k, v in info.items()):
            return row.metrics
    return None


def format_claims(claims: Sequence[Claim]) -> str:
    """A Markdown table of the claims and their verdicts."""
    marks = {AGREES: "✓ agrees", DISAGREES: "✗ disagrees", NOT_RUN: "– not run"}
    lines = ["| where | the paper says | this run | the numbers |", "|---|---|---|---|"]
    lines += [f"| {c.source} | {c.text} | {marks[c.verdict]} | {c.evidence} |" for c in claims]
    agreed = sum(c.verdict == AGREES for c in claims)
    checked = sum(c.verdict != NOT_RUN for c in claims)
    return "\n".join(lines) + f"\n\n{agreed} of {checked} claims checked agree with the paper.\n"
