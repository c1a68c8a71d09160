"""Table II: stages x CSFA, with L_r and ref-d (the input of the paper's final model)."""

from __future__ import annotations

from collections.abc import Sequence

from msdpn_bench import paper
from msdpn_bench.experiments import registry
from msdpn_bench.experiments.ablation import Ablation, AblationError, Variant
from msdpn_bench.metrics import DepthMetrics
from msdpn_bench.report.claims import (
    Claim,
    all_of,
    beats,
    judge,
    metrics_text,
    not_run,
    per_seed,
    row_metrics,
)
from msdpn_bench.report.tables import ComparisonTable


def csfa_variants(input_method: str = "ref-d") -> list[Variant]:
    """1xRes-18; 2xRes-18 without CSFA, with the connection, with connection + conv; 4xRes-18
    with connection + conv. L_r, regression head."""
    shapes = ((1, "conv"), (2, "none"), (2, "connection"), (2, "conv"), (4, "conv"))
    return [Variant(f"{n}-{c}" if n > 1 else "1", input_method,
                    {"stages": n, "head": "regression"} | ({"csfa": c} if n > 1 else {}))
            for n, c in shapes]


#: Sec. V-A on the 4-stage row: its RMSE is lower than 2 stages', by less than 2 stages' is below 1's.
GAIN = "4 stages: smaller errors, yet its performance gain is decreased"


def gain_claim(one: DepthMetrics | None, two: DepthMetrics | None, four: DepthMetrics | None) -> Claim:
    """:data:`GAIN`: 4 stages beat 2, and the gain of 4 over 2 is smaller than that of 2 over 1
    (the paper's 6 mm against 21), paired by seed."""
    rows = {"1 stage": one, "2 stages": two, "4 stages": four}
    if one is None or two is None or four is None:
        return not_run("Sec. V-A", GAIN, f"no row for {', '.join(n for n, m in rows.items() if m is None)}")
    digits = 0 if one.units == "mm" else 3
    evidence = (f"gain of 2 stages over 1: {one.rmse - two.rmse:.{digits}f} {one.units}, of 4 over 2: "
                f"{two.rmse - four.rmse:.{digits}f} {one.units}; " + "; ".join(f"{n}: {metrics_text(m)}" for n, m in rows.items()))
    shrinks = [(a.rmse - b.rmse) - (b.rmse - c.rmse) for a, b, c in per_seed(one, two, four)]
    return all_of("Sec. V-A", GAIN, [
        beats("Sec. V-A", "4 stages beat 2", ("4 stages", four), ("2 stages", two)),
        judge("Sec. V-A", "the gain of 4 stages over 2 is smaller than that of 2 over 1", shrinks, evidence, one.units),
    ], evidence)


def csfa_claims(table: ComparisonTable | None) -> list[Claim]:
    """Stacking alone does not help; each part of CSFA does; more stages help, by less."""
    rows = table.rows if table is not None else []

    def r(name: str) -> DepthMetrics | None:
        return row_metrics(rows, row=name)

    return [
        beats("Table II", "2 stages (with CSFA) beat 1", ("2 stages", r("2-conv")), ("1 stage", r("1"))),
        beats("Table II", "stacking 2 stages without CSFA is worse than 1",
              ("1 stage", r("1")), ("2 stages, no CSFA", r("2-none"))),
        beats("Table II", "CSFA's connection helps", ("connection", r("2-connection")), ("none", r("2-none"))),
        beats("Table II", "CSFA's 1x1 convolutions help further", ("connection + conv", r("2-conv")),
              ("connection", r("2-connection"))),
        beats("Table II", "4 stages beat 2", ("4 stages", r("4-conv")), ("2 stages", r("2-conv"))),
        gain_claim(r("1"), r("2-conv"), r("4-conv")),
    ]


def _variants(input_methods: Sequence[str] | None) -> list[Variant]:
    if input_methods and len(input_methods) != 1:
        raise AblationError("--table csfa takes one input method (the paper's: ref-d)")
    return csfa_variants(input_methods[0] if input_methods else "ref-d")


registry.register(Ablation(name="csfa", label="Table II", order=30, varies="stages x CSFA ({input_method})",
                           variants_for=_variants, claims_of=csfa_claims, paper=paper.TABLE_II))
