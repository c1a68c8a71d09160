"""Student's t, exactly, for the paired rule of the claims (no scipy): the two-sided 95% critical
value for ``df`` degrees of freedom, 12.71 for 1, 4.30 for 2, 2.78 for 4, 1.96 in the limit."""

from __future__ import annotations

import math
from functools import cache


def central_probability(t: float, df: int) -> float:
    """P(|T| < t) for Student's t with ``df`` (an integer >= 1) degrees of freedom, ``t >= 0``.

    The closed form for integer degrees of freedom (Abramowitz and Stegun 26.7.3-4): with
    theta = atan(t / sqrt(df)), a finite series in cos(theta)^2, odd and even ``df`` apart.
    """
    theta = math.atan(t / math.sqrt(df))
    c2 = math.cos(theta) ** 2
    if df % 2:  # 2/pi * (theta + sin cos (1 + 2/3 c2 + 2*4/(3*5) c2^2 + ...)), df - 3 over 2 terms
        term, total = 1.0, 1.0 if df > 1 else 0.0
        for k in range(1, (df - 1) // 2):
            term *= 2 * k / (2 * k + 1) * c2
            total += term
        return 2 / math.pi * (theta + math.sin(theta) * math.cos(theta) * total)
    term, total = 1.0, 1.0  # sin (1 + 1/2 c2 + 1*3/(2*4) c2^2 + ...), df / 2 terms
    for k in range(1, df // 2):
        term *= (2 * k - 1) / (2 * k) * c2
        total += term
    return math.sin(theta) * total


@cache
def t_critical(df: int, confidence: float = 0.95) -> float:
    """The t with P(|T| < t) = ``confidence`` for ``df`` degrees of freedom (two-sided), to 1e-9."""
    if df < 1:
        raise ValueError(f"Student's t needs 1 or more degrees of freedom, got {df}")
    low, high = 0.0, 1.0
    while central_probability(high, df) < confidence:
        high *= 2
    while high - low > 1e-9:
        mid = (low + high) / 2
        low, high = (mid, high) if central_probability(mid, df) < confidence else (low, mid)
    return (low + high) / 2
