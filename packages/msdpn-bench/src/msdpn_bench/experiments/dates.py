"""Fig. 6: on NCLT, MSDPN with proj-d and with ref-d, evaluated per test date (the store's
sequences are its dates), drawn as ``dates.png``. The runs are the comparison's, trained once;
like the paper's (Sec. IV-A), they start from the KITTI model when ``reproduce`` has one
(``--init-from``, or the KITTI runs in the same cache)."""

from __future__ import annotations

from collections.abc import Sequence

from msdpn_core.inputs import LASER_INPUT_METHODS

from msdpn_bench.evaluate import EvalResult
from msdpn_bench.experiments import registry
from msdpn_bench.experiments.plan import Measured, Plan
from msdpn_bench.experiments.registry import Context
from msdpn_bench.report.claims import AGREES, DISAGREES, Claim, beats, not_run
from msdpn_bench.report.plots import plot_per_sequence

PICTURE = "dates.png"
#: The test date the paper calls snowy, where it finds ref-d's lead largest (Sec. V-B).
SNOWY = "2012-01-15"
#: The paper's figures for ref-d over the test dates (Sec. V-B): RMSE in metres, delta_1 in %.
PAPER_REF_D = (4.77, 71.83)
#: How close ours must come to :data:`PAPER_REF_D` to agree: 10% of the RMSE, 5 points of delta_1.
TOLERANCE = (0.10, 5.0)


def dates_claims(results: dict[str, EvalResult] | None) -> list[Claim]:
    """Fig. 6 (Sec. V-B): ref-d beats proj-d on every test date; its lead is largest on the snowy
    2012-01-15; it reaches the paper's 4.77 m RMSE and 71.83% delta_1 (within :data:`TOLERANCE`)."""
    by = {r.input_method: r for r in (results or {}).values()}
    texts = ("ref-d beats proj-d on every test date", f"ref-d's lead over proj-d is largest on the snowy {SNOWY}",
             "ref-d reaches 4.77 m RMSE and 71.83% δ1 over the test dates")
    if not {"proj-d", "ref-d"} <= set(by):
        return [not_run("Fig. 6", text, "needs MSDPN's proj-d and ref-d runs") for text in texts]
    ref, proj = by["ref-d"].by_sequence, by["proj-d"].by_sequence
    dates = sorted(ref.keys() & proj.keys())
    each = [beats("Fig. 6", d, ("ref-d", ref[d]), ("proj-d", proj[d])) for d in dates]
    evidence = "; ".join(f"{d}: ref-d {ref[d].rmse:.3g}, proj-d {proj[d].rmse:.3g} {ref[d].units}" for d in dates)
    out = [Claim("Fig. 6", texts[0], AGREES if dates and all(c.verdict == AGREES for c in each) else DISAGREES,
                 evidence)]
    snowy = [d for d in dates if SNOWY in d]
    if snowy:
        lead = {d: proj[d].rmse - ref[d].rmse for d in dates}
        out.append(Claim("Fig. 6", texts[1], AGREES if max(lead, key=lead.get) == snowy[0] else DISAGREES,
                         "; ".join(f"{d}: {lead[d]:+.3g} {ref[d].units}" for d in dates)))
    else:
        out.append(not_run("Fig. 6", texts[1], f"no test date {SNOWY} in this store"))
    m = by["ref-d"].overall
    rmse_m = m.rmse / 1000 if m.units == "mm" else m.rmse
    close = abs(rmse_m - PAPER_REF_D[0]) <= TOLERANCE[0] * PAPER_REF_D[0] and abs(m.delta1 - PAPER_REF_D[1]) <= TOLERANCE[1]
    out.append(Claim("Fig. 6", texts[2], AGREES if close else DISAGREES,
                     f"ours: {rmse_m:.2f} m, δ1 {m.delta1:.2f}% (agrees within 10% of the RMSE and 5 points of δ1)"))
    return out


class Dates(registry.Experiment):
    """RMSE and delta_1 per test date, proj-d against ref-d."""

    name = "dates"
    label = "Fig. 6"
    protocols = ("nclt",)
    order = 60
    stem = "dates"

    def plan(self, ctx: Context) -> Plan:
        runs = [ctx.runner.plan_run(ctx.base.for_run("msdpn", method), init_from=ctx.start_of("msdpn", method))
                for method in LASER_INPUT_METHODS]
        return Plan.each_once([(f"msdpn {r.input_method}", r) for r in runs])

    def value(self, ctx: Context, measured: Sequence[Measured]) -> dict[str, EvalResult]:
        return {m.evaluation.name: m.result for m in measured}

    def write(self, ctx: Context, measured: Sequence[Measured], value: dict[str, EvalResult]) -> tuple[str, ...]:
        plot_per_sequence(value, ctx.runner.path(PICTURE),
                          title=f"{ctx.dataset.name} [{ctx.base.data.eval_split}], per date")
        return (PICTURE,)

    def claims(self, ctx: Context, value: dict[str, EvalResult] | None) -> list[Claim]:
        return dates_claims(value)

    def section(self, ctx: Context, value: dict[str, EvalResult]) -> str:
        starts = ctx.init_from or {}
        start = ("Like the paper's (Sec. IV-A), both runs start from the KITTI model: " +
                 ", ".join(f"{method} from `{path}`" for (_, method), path in sorted(starts.items()))
                 if starts else
                 f"Unlike the paper's, which start from its KITTI model (Sec. IV-A), these runs start from "
                 f"{'ImageNet' if ctx.base.weights else 'scratch'}: no KITTI run was at hand (run `msdpn-bench "
                 "reproduce --dataset kitti` into the same `--cache` first, or pass `--init-from`).")
        return (f"## Fig. 6: per test date\n\n{start}\n\nThe paper (Sec. V-B): ref-d is better than proj-d on every "
                f"test date, with 4.77 m RMSE and 71.83% δ1, and its lead grows on the snowy {SNOWY}.\n\n"
                f"![RMSE and δ1 per date]({PICTURE})\n")


registry.register(Dates())
