"""Checking the paper's claims against a run's numbers: the verdicts and how they are shown.

Each experiment (:mod:`msdpn_bench.experiments`) lists every sentence of the paper its numbers
check ("2 stages beat 1"), whether or not its rows were run, with :func:`beats`, so that a report
is computed from the results rather than written by hand, and hides no claim. "Beats" means a
lower RMSE, the paper's measure of first resort; every verdict prints RMSE and delta_1 beside it.

With several seeds a claim is judged on the paired differences (the same seed gives both rows
the same sample order): it *agrees* or *disagrees* when the mean difference exceeds twice its
standard error and every seed's difference has the same sign; otherwise it is *within seed
spread*. With one seed the sign of the one difference decides. With training budgets a claim is
judged at every budget (:func:`over_budgets`): it holds from the smallest budget after which it
agrees at every budget run, or not within the budgets run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from msdpn_bench.metrics import DepthMetrics
from msdpn_bench.report.tables import ResultRow

AGREES, DISAGREES, WITHIN_SPREAD, NOT_RUN = "agrees", "disagrees", "within seed spread", "not run"
#: The rule a verdict follows, as the report states it.
RULE = ("With several seeds a claim agrees or disagrees when the mean paired difference (same seed, "
        "same sample order) exceeds twice its standard error and every seed's difference has the same "
        "sign; otherwise it is within seed spread. With one seed the sign of the difference decides.")


@dataclass(frozen=True)
class Claim:
    """One sentence of the paper and what this run says of it.

    Attributes:
        source: where the paper says it, e.g. ``"Table II"``.
        text: the claim, e.g. ``"2 stages beat 1"``.
        verdict: ``"agrees"``, ``"disagrees"``, ``"within seed spread"`` or ``"not run"`` (then
            ``evidence`` says why).
        evidence: the numbers compared.
        by_budget: with budgets, ``(budget, verdict)`` at each one, ascending.
        holds_from: with budgets, the smallest budget from which it agrees at every budget run.
    """

    source: str
    text: str
    verdict: str
    evidence: str = ""
    by_budget: tuple[tuple[float, str], ...] = ()
    holds_from: float | None = None


def metrics_text(m: DepthMetrics) -> str:
    """``"RMSE 491 mm, δ1 90.5%"``: what a verdict shows of a row (``± std`` over seeds)."""
    digits = 0 if m.units == "mm" else 3
    spread = f" ± {m.std('rmse'):.{digits}f}" if m.seeds else ""
    return f"RMSE {m.rmse:.{digits}f}{spread} {m.units}, δ1 {m.delta1:.1f}%"


def not_run(source: str, text: str, because: str) -> Claim:
    """A claim this run cannot judge, and why."""
    return Claim(source, text, NOT_RUN, because)


def beats(source: str, text: str, winner: tuple[str, DepthMetrics | None],
          loser: tuple[str, DepthMetrics | None]) -> Claim:
    """The claim that ``winner`` has the lower RMSE; each is ``(name, metrics or None when the
    row was not run)``; seeds paired as the module docstring says."""
    (w_name, w), (l_name, lo) = winner, loser
    if w is None or lo is None:
        missing = ", ".join(name for name, m in (winner, loser) if m is None)
        return not_run(source, text, f"no row for {missing}")
    evidence = f"{w_name}: {metrics_text(w)}; {l_name}: {metrics_text(lo)}"
    if len(w.seeds) >= 2 and len(w.seeds) == len(lo.seeds):
        diffs = [b.rmse - a.rmse for a, b in zip(w.seeds, lo.seeds, strict=True)]  # > 0: the winner's lower
        mean = sum(diffs) / len(diffs)
        se = math.sqrt(sum((d - mean) ** 2 for d in diffs) / (len(diffs) - 1) / len(diffs))
        digits = 0 if w.units == "mm" else 3
        evidence += f"; paired difference {mean:.{digits + 1}f} ± {se:.{digits + 1}f} (SE) {w.units}"
        one_sign = all(d > 0 for d in diffs) or all(d < 0 for d in diffs)
        if abs(mean) > 2 * se and one_sign:
            return Claim(source, text, AGREES if mean > 0 else DISAGREES, evidence)
        return Claim(source, text, WITHIN_SPREAD, evidence)
    return Claim(source, text, AGREES if w.rmse < lo.rmse else DISAGREES, evidence)


def row_metrics(rows: Sequence[ResultRow], **info: str) -> DepthMetrics | None:
    """The metrics of the row whose ``info`` (and input method, as ``input``) match."""
    for row in rows:
        fields = {**row.info, "input": row.input_method}
        if all(fields.get(k) == v for k, v in info.items()):
            return row.metrics
    return None


def over_budgets(per_budget: Mapping[float, Sequence[Claim]]) -> list[Claim]:
    """Each claim judged at every budget (the same claims, in the same order, at each) as one:
    agrees, holding from the smallest budget after which it agrees at every budget; within seed
    spread or disagrees (not within the budgets run) as at the largest budget; not run when it
    was run at none."""
    budgets = sorted(per_budget)
    if len(budgets) == 1:
        return list(per_budget[budgets[0]])
    out = []
    for k, last in enumerate(per_budget[budgets[-1]]):
        verdicts = tuple((b, per_budget[b][k].verdict) for b in budgets)
        holds_from = None
        for b, verdict in reversed(verdicts):
            if verdict != AGREES:
                break
            holds_from = b
        if all(v == NOT_RUN for _, v in verdicts):
            verdict = NOT_RUN
        elif holds_from is not None:
            verdict = AGREES
        else:
            verdict = WITHIN_SPREAD if last.verdict == WITHIN_SPREAD else DISAGREES
        out.append(replace(last, verdict=verdict, by_budget=verdicts, holds_from=holds_from))
    return out


def _budget(b: float) -> str:
    return f"{b:g}x"


def verdict_text(c: Claim) -> str:
    """The verdict as the report shows it."""
    if c.verdict == NOT_RUN:
        return f"– not run, because {c.evidence}"
    if c.by_budget:
        if c.verdict == AGREES:
            return f"✓ agrees from budget {_budget(c.holds_from)}"
        if c.verdict == WITHIN_SPREAD:
            return "≈ within seed spread (at the largest budget)"
        return "✗ not within the budgets run"
    return {AGREES: "✓ agrees", DISAGREES: "✗ disagrees", WITHIN_SPREAD: "≈ within seed spread"}[c.verdict]


def format_claims(claims: Sequence[Claim]) -> str:
    """A Markdown table of the claims and their verdicts (per budget when there are budgets),
    and how many agree."""
    marks = {AGREES: "✓", DISAGREES: "✗", WITHIN_SPREAD: "≈", NOT_RUN: "–"}
    budgets = any(c.by_budget for c in claims)
    head = "| where | the paper says | this run |" + (" per budget |" if budgets else "") + " the numbers |"
    lines = [head, "|---|---|---|" + ("---|" if budgets else "") + "---|"]
    for c in claims:
        per = " ".join(f"{_budget(b)} {marks[v]}" for b, v in c.by_budget)
        numbers = "" if c.verdict == NOT_RUN else c.evidence
        lines.append(f"| {c.source} | {c.text} | {verdict_text(c)} |" + (f" {per} |" if budgets else "")
                     + f" {numbers} |")
    agreed = sum(c.verdict == AGREES for c in claims)
    checked = sum(c.verdict != NOT_RUN for c in claims)
    return "\n".join(lines) + f"\n\n{agreed} of {checked} claims checked agree with the paper. {RULE}\n"
