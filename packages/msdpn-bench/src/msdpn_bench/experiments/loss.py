"""Table I: the loss (L_r + L_c against L_r alone) x input method, N = 2."""

from __future__ import annotations

from msdpn_core.inputs import LASER_INPUT_METHODS

from msdpn_bench import paper
from msdpn_bench.experiments import registry
from msdpn_bench.experiments.ablation import Ablation, Variant
from msdpn_bench.report.claims import Claim, beats, row_metrics
from msdpn_bench.report.tables import ComparisonTable


def loss_variants(input_methods: tuple[str, ...] = LASER_INPUT_METHODS) -> list[Variant]:
    """L_r + L_c (a bin head, Liao's loss) and L_r alone, x input method; N = 2.

    The L_r rows have the same arguments as Table II's 2xRes-18 conv row, so they share one
    cached run.
    """
    rows = []
    for loss, head in (("liao", "bins"), ("l1", "regression")):
        for method in input_methods:
            rows.append(Variant(f"{loss}-{method}", method, {"stages": 2, "csfa": "conv", "head": head}, loss))
    return rows


def loss_claims(table: ComparisonTable | None) -> list[Claim]:
    """L_r alone beats L_r + L_c for both inputs; with L_r + L_c, ref-d beats proj-d."""
    rows = table.rows if table is not None else []
    out = [beats("Table I", f"L_r alone beats L_r + L_c with {m}", ("L_r", row_metrics(rows, row=f"l1-{m}")),
                 ("L_r + L_c", row_metrics(rows, row=f"liao-{m}"))) for m in ("proj-d", "ref-d")]
    out.append(beats("Table I", "with L_r + L_c, ref-d beats proj-d", ("ref-d", row_metrics(rows, row="liao-ref-d")),
                     ("proj-d", row_metrics(rows, row="liao-proj-d"))))
    return out


registry.register(Ablation(
    name="loss", label="Table I", order=20, varies="loss x input method (N=2)",
    variants_for=lambda methods: loss_variants(tuple(methods or LASER_INPUT_METHODS)), claims_of=loss_claims,
    paper=paper.TABLE_I, paper_key=lambda row: (row.info["loss"], row.input_method)))
