"""The verdicts: Student's t for the paired rule, one seed held against a measured spread,
"disagrees" said across budgets, and the claims of Sec. V-A (4 stages' smaller gain) and Sec. V-C
(KITTI's higher δ1)."""

from __future__ import annotations

import pytest
from msdpn_bench.experiments.compare import compare_claims
from msdpn_bench.experiments.csfa import GAIN, csfa_claims, gain_claim
from msdpn_bench.metrics import DepthMetrics
from msdpn_bench.report import claims as c
from msdpn_bench.report.spreads import Spread, measured_spread
from msdpn_bench.report.student import t_critical
from msdpn_bench.report.tables import ComparisonTable, ResultRow


def _one(rmse: float, delta1: float = 50.0) -> DepthMetrics:
    return DepthMetrics(rmse, 0.1, delta1, 80.0, 90.0, 100, 1, "mm", "pixels")


def _m(*rmse: float) -> DepthMetrics:
    """One seed's metrics, or the mean of several seeds'."""
    return _one(rmse[0]) if len(rmse) == 1 else DepthMetrics.mean_of([_one(r) for r in rmse])


def test_t_is_students_two_sided_95_percent_point() -> None:
    # the values the issue names, and the normal's 1.96 in the limit
    assert [round(t_critical(df), 2) for df in (1, 2, 4)] == [12.71, 4.30, 2.78]
    assert t_critical(3) == pytest.approx(3.182, abs=1e-3) and t_critical(9) == pytest.approx(2.262, abs=1e-3)
    assert t_critical(10_000) == pytest.approx(1.960, abs=1e-3)
    with pytest.raises(ValueError, match="degrees of freedom"):
        t_critical(0)


def test_two_seeds_need_t_not_two_standard_errors() -> None:
    # paired differences 7 and 5.5 mm (the probe of issue 25): 8.3 SE, past 2 but not 12.71
    probe = c.beats("x", "a beats b", ("a", _m(537, 471.5)), ("b", _m(544, 477)))
    assert probe.verdict == c.WITHIN_SPREAD and "needs 12.71 SE" in probe.evidence
    # 10 and 10.5 mm: 41 SE, a verdict either way
    assert c.beats("x", "a beats b", ("a", _m(500, 480)), ("b", _m(510, 490.5))).verdict == c.AGREES
    assert c.beats("x", "b beats a", ("b", _m(510, 490.5)), ("a", _m(500, 480))).verdict == c.DISAGREES
    # three seeds: 4.30 SE; differences 10, 12, 14 are 10.4 SE
    three = c.beats("x", "a beats b", ("a", _m(500, 480, 470)), ("b", _m(510, 492, 484)))
    assert three.verdict == c.AGREES and three.seeds == 3 and "needs 4.30 SE" in three.evidence
    # ... and 2, 12, 22 mm only 2.0 SE: within seed spread, though every seed agrees
    assert c.beats("x", "a beats b", ("a", _m(500, 480, 470)), ("b", _m(502, 492, 492))).verdict == c.WITHIN_SPREAD


def test_one_seed_is_held_against_the_spread_measured_for_its_budget() -> None:
    spread = measured_spread("synthetic", "quick", 10)
    assert spread is not None and spread.values["rmse"] == pytest.approx(21.3)
    assert "ablation-csfa-seeds-curves.json" in spread.source and "10x" in spread.source
    assert measured_spread("synthetic", "quick", 2) is None and measured_spread("kaist", "paper", 10) is None
    assert measured_spread("synthetic", "quick", None) is None
    small = c.beats("x", "a beats b", ("a", _m(500)), ("b", _m(515)))
    assert small.verdict == c.AGREES and small.difference == 15 and small.seeds == 1
    held = c.held_against(small, spread)
    assert held.verdict == c.WITHIN_SPREAD and "+15 mm is within the seed spread of 21.3 mm" in held.evidence
    assert spread.source in held.evidence
    large = c.held_against(c.beats("x", "b beats a", ("b", _m(530)), ("a", _m(500))), spread)
    assert large.verdict == c.DISAGREES and "-30 mm is beyond the seed spread" in large.evidence
    # no measured spread: the sign stands, as it did; several seeds: the paired rule decides
    assert c.held_against(small, None) == small
    paired = c.beats("x", "a beats b", ("a", _m(500, 480)), ("b", _m(510, 490.5)))
    assert c.held_against(paired, spread) == paired
    # δ1 is held against δ1's spread, in points
    d1 = c.beats("x", "a has a higher δ1", ("a", _one(500, 81.0)), ("b", _one(500, 80.0)), metric="delta1")
    assert d1.verdict == c.AGREES and d1.difference == pytest.approx(1.0)
    assert c.held_against(d1, Spread({"delta1": 2.09}, "mm", "here")).verdict == c.WITHIN_SPREAD
    # a claim of several comparisons holds each of them
    both = c.all_of("x", "a beats b and c", [small, c.beats("x", "a beats c", ("a", _m(500)), ("c", _m(600)))])
    assert both.verdict == c.AGREES
    assert c.held_against(both, spread).verdict == c.WITHIN_SPREAD


def test_a_paired_disagrees_across_budgets_says_disagrees() -> None:
    def claims(*verdicts: str) -> list[c.Claim]:
        return [c.Claim("Table II", f"claim {i}", v, "numbers") for i, v in enumerate(verdicts)]

    judged = c.over_budgets({1.0: claims(c.AGREES, c.DISAGREES), 4.0: claims(c.AGREES, c.AGREES),
                             10.0: claims(c.DISAGREES, c.AGREES)})
    assert judged[0].verdict == c.DISAGREES
    assert c.verdict_text(judged[0]) == "✗ disagrees (at the largest budget)"
    assert "not within the budgets run" not in c.format_claims(judged)
    assert "Student's t for n - 1 degrees of freedom (12.71 for 2 seeds" in c.format_claims(judged)


def _row(method: str, rmse: float, delta1: float = 50.0, **info: object) -> ResultRow:
    return ResultRow(method, str(info.get("model", "msdpn")), "", None, None, (8, 8), _one(rmse, delta1), dict(info))


def test_four_stages_smaller_errors_yet_a_smaller_gain() -> None:
    def gain(**rmse: float) -> c.Claim:
        rows = ComparisonTable([_row("ref-d", v, row=k.replace("_", "-").lstrip("r")) for k, v in rmse.items()])
        [found] = [x for x in csfa_claims(rows) if x.text == GAIN]
        return found

    # the paper's Table II: 512, 491, 485 mm; gains 21 then 6
    paper = gain(r1=512, r2_conv=491, r4_conv=485)
    assert paper.verdict == c.AGREES and paper.source == "Sec. V-A" and "of 4 over 2: 6 mm" in paper.evidence
    assert gain(r1=512, r2_conv=491, r4_conv=460).verdict == c.DISAGREES  # the gain grew: 31 > 21
    assert gain(r1=512, r2_conv=491, r4_conv=495).verdict == c.DISAGREES  # 4 stages behind 2
    assert gain(r1=512, r2_conv=491).verdict == c.NOT_RUN and "4 stages" in gain(r1=512, r2_conv=491).evidence
    # paired by seed: gains 21 then 6 at both seeds, a verdict past t(1)
    assert gain_claim(_m(512, 500), _m(491, 479.5), _m(485, 473)).verdict == c.AGREES


def test_kitti_msdpn_has_the_highest_delta1_with_proj_d() -> None:
    def verdict(**delta1: float) -> c.Claim:
        rows = [_row("proj-d", 4000, d, model=name.replace("_", "-")) for name, d in delta1.items()]
        [found] = [x for x in compare_claims(ComparisonTable(rows), "Table IV") if "higher δ1" in x.text]
        return found

    paper = verdict(msdpn=91.5, liao=87.4, ma_karaman=91.1, cheng_cspn=90.9)
    assert paper.verdict == c.AGREES and paper.source == "Sec. V-C"
    assert paper.text == "MSDPN has a higher δ1 than the other methods with proj-d on KITTI"
    assert {p.text for p in paper.parts} == {f"a higher δ1 than {m}" for m in ("liao", "ma-karaman", "cheng-cspn")}
    assert verdict(msdpn=91.5, liao=87.4, ma_karaman=92.0, cheng_cspn=90.9).verdict == c.DISAGREES
    missing = verdict(msdpn=91.5, liao=87.4, ma_karaman=91.1)
    assert missing.verdict == c.NOT_RUN and "cheng-cspn" in missing.evidence
    # Table III makes no such claim
    assert not [x for x in compare_claims(ComparisonTable([]), "Table III") if "higher δ1" in x.text]
