"""Params and MACs: the paper's Table III numbers and the reconstruction's exact counts."""

from __future__ import annotations

import pytest
import torch
from msdpn_models.architectures import BUILTIN_MODELS
from msdpn_models.complexity import Profile, profile_model

BUILDERS = {name: builder for name, builder, _ in BUILTIN_MODELS}
CARDS = {name: card for name, _, card in BUILTIN_MODELS}

# (model, config, exact params of the reconstruction, its MACs at 228x304, paper tolerance
#  on params / MACs when the card has the paper's numbers for this config)
CASES = [
    ("msdpn", {}, 47_378_624, 30.05e9, (0.005, 0.01)),
    ("msdpn", {"csfa": "connection"}, 47_198_400, 29.80e9, None),
    ("msdpn", {"stages": 1}, 23_603_904, 14.98e9, None),
    ("msdpn", {"stages": 4}, 94_928_064, 60.18e9, None),
    ("ma-karaman", {}, 63_566_144, 42.76e9, (0.005, 0.01)),
    ("ma-karaman", {"backbone": "resnet18"}, 13_684_656, 5.00e9, None),
    ("liao", {}, 48_702_464, 39.98e9, (0.01, 0.02)),
    ("cheng-cspn", {}, 23_608_512, 15.30e9, None),
]


@pytest.mark.parametrize(("name", "config", "params", "macs", "paper_tol"), CASES)
def test_params_and_macs_at_228x304(name, config, params, macs, paper_tol) -> None:
    with torch.device("meta"):  # nothing allocated or computed, counts only
        model = BUILDERS[name](**config)
    got = profile_model(model, (228, 304))
    assert got.params == params
    assert abs(got.macs - macs) / macs < 0.001
    if paper_tol is not None:
        card = CARDS[name]
        assert abs(got.params - card.paper_params) / card.paper_params < paper_tol[0]
        assert abs(got.macs - card.paper_macs) / card.paper_macs < paper_tol[1]


def test_meta_counts_equal_real_counts_at_an_odd_size() -> None:
    real = BUILDERS["cheng-cspn"](input_method="rgb", cspn_steps=2)
    with torch.device("meta"):
        meta = BUILDERS["cheng-cspn"](input_method="rgb", cspn_steps=2)
    got = profile_model(real, (57, 83))
    assert got == profile_model(meta, (57, 83))
    assert isinstance(got, Profile) and got.macs > 0 and real.training  # mode restored
    # rgb: a 3-channel stem, 64 * 7 * 7 fewer weights than the 4-channel default
    assert got.params == 23_608_512 - 64 * 49
