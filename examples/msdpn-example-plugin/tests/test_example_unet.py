"""The example plugin, used exactly as msdpn-bench uses a built-in: through msdpn_models."""

from __future__ import annotations

import inspect

import msdpn_models
import pytest
import torch
from msdpn_example_plugin import CARD
from msdpn_example_plugin.model import ExampleUNet
from msdpn_models.testing import check_model


def test_registered_through_its_entry_point():
    assert "example-unet" in msdpn_models.list_models()
    [info] = [p for p in msdpn_models.plugin_report().plugins if "example-unet" in p.models]
    assert (info.distribution, info.version) == ("msdpn-example-plugin", "0.1.0")
    assert info.entry_point == "example = msdpn_example_plugin"
    assert msdpn_models.get_card("example-unet") is CARD


def test_card_defaults_are_the_builders():
    params = inspect.signature(ExampleUNet).parameters
    assert CARD.defaults == {name: p.default for name, p in params.items()}


def test_card_says_what_msdpn_bench_reads():
    # check_model below holds the model to these: no sparse=, no stage outputs, any size
    assert not CARD.takes_sparse and not CARD.stage_outputs
    assert str(CARD.input_sizes) == "any size" and CARD.input_sizes.accepts((1, 1))
    assert msdpn_models.card_of(msdpn_models.create_model("example-unet", width=8)) is CARD


def test_conformance_for_every_input_method():
    report = check_model("example-unet", sizes=((24, 32), (19, 29)), config={"width": 8})
    assert [m.input_method for m in report.methods] == ["rgb", "proj-d", "ref-d"]


def test_ref_d_output_is_ref_d_plus_the_head():
    model = msdpn_models.create_model("example-unet", input_method="ref-d", width=8)
    with torch.no_grad():
        model.head.bias.fill_(0.25)
        model.head.weight.zero_()
    ref = torch.rand(1, 1, 21, 34) * 5
    out = model.predict(torch.rand(1, 3, 21, 34), ref)
    assert torch.allclose(out, ref + 0.25)
    assert model.training  # predict restores the mode


def test_unknown_option_is_refused_like_a_builtin():
    with pytest.raises(msdpn_models.ModelConfigError, match="did you mean width"):
        msdpn_models.create_model("example-unet", widht=8)


def test_it_learns():
    """A few Adam steps fit one proj-d sample far better than the initial guess."""
    torch.manual_seed(0)
    model = msdpn_models.create_model("example-unet", input_method="proj-d", width=8)
    rgb = torch.rand(2, 3, 16, 24)
    gt = 2.0 + 3.0 * rgb[:, :1]  # depth a function of the image
    sparse = gt * (torch.rand_like(gt) < 0.1)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-2)
    losses = []
    for _ in range(30):
        loss = (model(rgb, sparse) - gt).abs().mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(loss.item())
    assert losses[-1] < 0.25 * losses[0]
