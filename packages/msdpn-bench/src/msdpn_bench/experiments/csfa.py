"""Table II: stages x CSFA, with L_r and ref-d (the input of the paper's final model)."""

from __future__ import annotations

from collections.abc import Sequence

from msdpn_bench import paper
from msdpn_bench.experiments import registry
from msdpn_bench.experiments.ablation import Ablation, AblationError, Variant
from msdpn_bench.metrics import DepthMetrics
from msdpn_bench.report.claims import Claim, beats, row_metrics
from msdpn_bench.report.tables import ComparisonTable


def csfa_variants(input_method: str = "ref-d") -> list[Variant]:
    """1xRes-18; 2xRes-18 without CSFA, with the connection, with connection + conv; 4xRes-18
    with connection + conv. L_r, regression head."""
    shapes = ((1, "conv"), (2, "none"), (2, "connection"), (2, "conv"), (4, "conv"))
    return [Variant(f"{n}-{c}" if n > 1 else "1", input_method,
                    {"stages": n, "head": "regression"} | ({"csfa": c} if n > 1 else {}))
            for n, c in shapes]


def csfa_claims(table: ComparisonTable | None) -> list[Claim]:
    """Stacking alone does not help; each part of CSFA does; more stages help."""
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
    ]


def _variants(input_methods: Sequence[str] | None) -> list[Variant]:
    if input_methods and len(input_methods) != 1:
        raise AblationError("--table csfa takes one input method (the paper's: ref-d)")
    return csfa_variants(input_methods[0] if input_methods else "ref-d")


registry.register(Ablation(name="csfa", label="Table II", order=30, varies="stages x CSFA ({input_method})",
                           variants_for=_variants, claims_of=csfa_claims, paper=paper.TABLE_II))
