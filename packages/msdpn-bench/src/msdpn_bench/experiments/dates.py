"""Fig. 6: on NCLT, MSDPN with proj-d and with ref-d, evaluated per test date (the store's
sequences are its dates), drawn as ``dates.png``. The runs are the comparison's, trained once."""

from __future__ import annotations

from collections.abc import Sequence

from msdpn_core.inputs import LASER_INPUT_METHODS

from msdpn_bench import paper
from msdpn_bench.evaluate import EvalResult
from msdpn_bench.experiments import registry
from msdpn_bench.experiments.core import Measured, Plan
from msdpn_bench.experiments.registry import Context, Outcome
from msdpn_bench.report.claims import AGREES, DISAGREES, NOT_RUN, Claim
from msdpn_bench.report.plots import plot_per_sequence

PICTURE = "dates.png"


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


class Dates(registry.Experiment):
    """RMSE and delta_1 per test date, proj-d against ref-d."""

    name = "dates"
    label = "Fig. 6"
    protocols = ("nclt",)
    order = 60

    def plan(self, ctx: Context) -> Plan:
        runs = [ctx.runner.plan(ctx.base.for_run("msdpn", method)) for method in LASER_INPUT_METHODS]
        return Plan.each_once([(f"msdpn {r.input_method}", r) for r in runs])

    def write(self, ctx: Context, measured: Sequence[Measured]) -> Outcome:
        results = {m.evaluation.name: m.result for m in measured}
        plot_per_sequence(results, ctx.runner.path(PICTURE),
                          title=f"{ctx.dataset.name} [{ctx.base.data.eval_split}], per date")
        return Outcome(results, (PICTURE,))

    def claims(self, ctx: Context, outcome: Outcome) -> list[Claim]:
        return dates_claims(outcome.value)

    def section(self, ctx: Context, outcome: Outcome) -> str:
        return (f"## Fig. 6: per test date\n\nThe paper: {paper.FIGURE_CLAIMS['fig6']}.\n\n"
                f"![RMSE and δ1 per date]({PICTURE})\n")


registry.register(Dates())
