"""Checking the paper's claims against a run's numbers: the verdicts and how they are shown.

Each experiment (:mod:`msdpn_bench.experiments`) lists every sentence of the paper its numbers
check ("2 stages beat 1"), whether or not its rows were run, with :func:`beats` (or
:func:`judge` on differences of its own, :func:`all_of` for a sentence that makes several
comparisons), so that a report is computed from the results rather than written by hand, and
hides no claim. "Beats" means a lower RMSE, the paper's measure of first resort (or a higher
delta_1 where the paper says so); every verdict prints RMSE and delta_1 beside it.

With several seeds a claim is judged on the paired differences (the same seed gives both rows
the same sample order): it *agrees* or *disagrees* when the mean difference exceeds t times its
standard error, t Student's two-sided 95% point for n - 1 degrees of freedom
(:func:`~msdpn_bench.report.student.t_critical`: 12.71 for 2 seeds, 4.30 for 3, 2.78 for 5),
and every seed's difference has the same sign; otherwise it is *within seed spread*. One seed is
not a verdict: its difference is held against the seed spread measured for that dataset, preset
and budget (:func:`held_against`, :mod:`~msdpn_bench.report.spreads`), within seed spread when
smaller; where none was measured its sign decides. With training budgets a claim is judged at
every budget (:func:`over_budgets`): it holds from the smallest budget after which it agrees at
every budget run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from msdpn_bench.metrics import DepthMetrics
from msdpn_bench.report.spreads import Spread
from msdpn_bench.report.student import t_critical
from msdpn_bench.report.tables import ResultRow

AGREES, DISAGREES, WITHIN_SPREAD, NOT_RUN = "agrees", "disagrees", "within seed spread", "not run"
#: The rule a verdict follows, as the report states it.
RULE = ("With several seeds a claim agrees or disagrees when the mean paired difference (same seed, "
        "same sample order) exceeds t times its standard error, t the two-sided 95% point of Student's t "
        "for n - 1 degrees of freedom (12.71 for 2 seeds, 4.30 for 3, 2.78 for 5), and every seed's "
        "difference has the same sign; otherwise it is within seed spread. One seed is not a verdict: "
        "a difference smaller than the seed spread measured for that dataset, preset and budget (named "
        "beside it) is within seed spread; where none was measured, the sign of the difference decides.")
#: Metrics where higher is better; the others (RMSE, REL) are errors.
HIGHER_IS_BETTER = ("delta1", "delta2", "delta3")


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
        metric: what ``difference`` measures (``"rmse"``, ``"delta1"``).
        difference: by how much the claim holds (> 0) or fails (< 0), the mean over ``seeds``,
            in the RMSE's unit or percentage points; ``None`` for a claim of several comparisons.
        seeds: the seeds ``difference`` pairs (1: one seed, held against a measured spread).
        parts: the comparisons a claim of several (:func:`all_of`) is made of.
    """

    source: str
    text: str
    verdict: str
    evidence: str = ""
    by_budget: tuple[tuple[float, str], ...] = ()
    holds_from: float | None = None
    metric: str = "rmse"
    difference: float | None = None
    seeds: int = 1
    parts: tuple[Claim, ...] = ()


def metrics_text(m: DepthMetrics) -> str:
    """``"RMSE 491 mm, δ1 90.5%"``: what a verdict shows of a row (``± std`` over seeds)."""
    digits = 0 if m.units == "mm" else 3
    spread = f" ± {m.std('rmse'):.{digits}f}" if m.seeds else ""
    return f"RMSE {m.rmse:.{digits}f}{spread} {m.units}, δ1 {m.delta1:.1f}%"


def not_run(source: str, text: str, because: str) -> Claim:
    """A claim this run cannot judge, and why."""
    return Claim(source, text, NOT_RUN, because)


def per_seed(*rows: DepthMetrics) -> list[tuple[DepthMetrics, ...]]:
    """The rows seed by seed, to be compared in pairs: one tuple per seed when every row has the
    same 2 or more seeds, else one tuple of the rows (their means) as they are."""
    n = len(rows[0].seeds)
    if n >= 2 and all(len(r.seeds) == n for r in rows):
        return list(zip(*(r.seeds for r in rows), strict=True))
    return [rows]


def judge(source: str, text: str, diffs: Sequence[float], evidence: str, units: str,
          metric: str = "rmse") -> Claim:
    """The verdict on a claim's differences, one per seed (> 0: it holds at that seed), in
    ``units``: the paired t rule with several seeds, the sign with one (see the module
    docstring; :func:`held_against` then holds it against a measured spread)."""
    n, mean = len(diffs), sum(diffs) / len(diffs)
    claim = Claim(source, text, AGREES if mean > 0 else DISAGREES, evidence, metric=metric, difference=mean,
                  seeds=n)
    if n == 1:
        return claim
    se = math.sqrt(sum((d - mean) ** 2 for d in diffs) / (n - 1) / n)
    t = t_critical(n - 1)
    digits = 1 if units == "mm" or metric != "rmse" else 4
    evidence += (f"; paired difference {mean:.{digits}f} ± {se:.{digits}f} (SE) {units}, "
                 f"needs {t:.2f} SE (t, {n - 1} degree{'s' if n > 2 else ''} of freedom)")
    one_sign = all(d > 0 for d in diffs) or all(d < 0 for d in diffs)
    verdict = claim.verdict if abs(mean) > t * se and one_sign else WITHIN_SPREAD
    return replace(claim, verdict=verdict, evidence=evidence)


def beats(source: str, text: str, winner: tuple[str, DepthMetrics | None],
          loser: tuple[str, DepthMetrics | None], metric: str = "rmse") -> Claim:
    """The claim that ``winner`` has the lower RMSE (or the better ``metric``: higher for the
    deltas); each is ``(name, metrics or None when the row was not run)``; seeds paired as the
    module docstring says."""
    (w_name, w), (l_name, lo) = winner, loser
    if w is None or lo is None:
        missing = ", ".join(name for name, m in (winner, loser) if m is None)
        return not_run(source, text, f"no row for {missing}")
    sign = -1.0 if metric in HIGHER_IS_BETTER else 1.0
    diffs = [sign * (getattr(b, metric) - getattr(a, metric)) for a, b in per_seed(w, lo)]
    units = w.units if metric == "rmse" else "%" if metric in HIGHER_IS_BETTER else ""
    return judge(source, text, diffs, f"{w_name}: {metrics_text(w)}; {l_name}: {metrics_text(lo)}", units, metric)


def _all(verdicts: Sequence[str]) -> str:
    """Several comparisons' verdicts as one: agrees when all agree, disagrees when one does."""
    if all(v == AGREES for v in verdicts):
        return AGREES
    return DISAGREES if DISAGREES in verdicts else WITHIN_SPREAD


def all_of(source: str, text: str, parts: Sequence[Claim], evidence: str | None = None) -> Claim:
    """A sentence that makes several comparisons (``parts``): it agrees when every one agrees,
    disagrees when one disagrees, and is within seed spread otherwise; not run when one was
    not. ``evidence`` defaults to each part's."""
    missing = [p for p in parts if p.verdict == NOT_RUN]
    if missing:
        return not_run(source, text, "; ".join(dict.fromkeys(p.evidence for p in missing)))
    if evidence is None:
        evidence = "; ".join(f"{p.text}: {p.evidence}" for p in parts)
    return Claim(source, text, _all([p.verdict for p in parts]), evidence, parts=tuple(parts))


def held_against(claim: Claim, spread: Spread | None) -> Claim:
    """``claim`` judged on one seed, held against a measured seed ``spread`` (``None``: none was
    measured, the sign stands): a difference smaller than the spread is within seed spread; the
    evidence names the spread either way. A claim of several comparisons holds each."""
    if spread is None or claim.verdict == NOT_RUN:
        return claim
    if claim.parts:
        parts = tuple(held_against(p, spread) for p in claim.parts)
        if parts == claim.parts:
            return claim
        note = f"; one seed, against the seed spread of {spread.source}"
        return replace(claim, verdict=_all([p.verdict for p in parts]), parts=parts, evidence=claim.evidence + note)
    if claim.seeds != 1 or claim.difference is None or claim.metric not in spread.values:
        return claim
    limit, unit = spread.values[claim.metric], spread.unit_of(claim.metric)
    within = abs(claim.difference) < limit
    note = (f"; one seed: {claim.difference:+.4g} {unit} is {'within' if within else 'beyond'} the seed spread "
            f"of {limit:.3g} {unit} measured for {spread.source}")
    return replace(claim, verdict=WITHIN_SPREAD if within else claim.verdict, evidence=claim.evidence + note)


def row_metrics(rows: Sequence[ResultRow], **info: str) -> DepthMetrics | None:
    """The metrics of the row whose ``info`` (and input method, as ``input``) match."""
    for row in rows:
        fields = {**row.info, "input": row.input_method}
        if all(fields.get(k) == v for k, v in info.items()):
            return row.metrics
    return None


def over_budgets(per_budget: Mapping[float, Sequence[Claim]]) -> list[Claim]:
    """Each claim judged at every budget (the same claims, in the same order, at each) as one:
    agrees, holding from the smallest budget after which it agrees at every budget; otherwise
    within seed spread or disagrees, as at the largest budget; not run when it was run at none."""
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
        return "✗ disagrees (at the largest budget)"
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
