"""The reference every msdpn-models benchmark reports against: a 2048^3 fp32 matmul.

The machine is shared, so absolute times swing with other load; a ratio to a matmul timed
between the rounds of the same benchmark does much less. The matmul is the practical peak of
this CPU (MKL's sgemm at the threads torch uses).
"""

from __future__ import annotations

import time

import pytest
import torch


class MatmulPeak:
    """Best fp32 GFLOP/s of an ``n``^3 matmul (2 n^3 flops) over the samples taken so far.

    Call :meth:`sample` between timed rounds (e.g. as ``benchmark.pedantic``'s ``setup``).
    """

    def __init__(self, n: int = 2048) -> None:
        self.n = n
        self._a, self._b = torch.rand(n, n), torch.rand(n, n)
        torch.mm(self._a, self._b)  # warm up
        self.best_s = float("inf")

    def sample(self) -> None:
        start = time.perf_counter()
        torch.mm(self._a, self._b)
        self.best_s = min(self.best_s, time.perf_counter() - start)

    @property
    def gflops(self) -> float:
        return 2 * self.n**3 / self.best_s / 1e9


@pytest.fixture
def matmul_peak() -> MatmulPeak:
    """A fresh :class:`MatmulPeak` for one benchmark."""
    return MatmulPeak()
