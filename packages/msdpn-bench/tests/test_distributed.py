"""The global-batch sampler: N processes see exactly the batches of one, order from (seed, epoch)."""

from __future__ import annotations

import pytest
from msdpn_bench.distributed import GlobalBatchSampler
from msdpn_core.errors import MsdpnError


def test_ranks_split_each_global_batch_of_the_single_process_run() -> None:
    one = GlobalBatchSampler(22, batch_size=4, seed=3)
    ranks = [GlobalBatchSampler(22, batch_size=4, seed=3, rank=r, world_size=2) for r in range(2)]
    for epoch in (0, 1):
        for s in [one, *ranks]:
            s.set_epoch(epoch)
        single = list(one)
        assert len(single) == 5 and all(len(b) == 4 for b in single)  # the partial last batch is dropped
        split = [a + b for a, b in zip(*(list(s) for s in ranks), strict=True)]
        assert split == single
    one.set_epoch(0)
    first = list(one)
    one.set_epoch(1)
    assert list(one) != first
    one.set_epoch(0)
    assert list(one) == first  # from (seed, epoch) alone: what a resumed run relies on


def test_refuses_batches_that_do_not_fit() -> None:
    with pytest.raises(MsdpnError, match="not a multiple of 3"):
        GlobalBatchSampler(10, batch_size=4, seed=0, world_size=3)
    with pytest.raises(MsdpnError, match="fewer than one batch"):
        GlobalBatchSampler(3, batch_size=4, seed=0)
