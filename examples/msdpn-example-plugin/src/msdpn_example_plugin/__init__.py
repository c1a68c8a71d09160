"""An example msdpn model plugin: registers ``example-unet`` through the ``msdpn.models`` hook.

This module is the entry point (see pyproject.toml). It imports only msdpn_models' public API.
"""

from __future__ import annotations

from msdpn_models import INPUT_METHODS, InputSizes, ModelCard, hookimpl

from msdpn_example_plugin.model import ExampleUNet

#: The version of the msdpn plugin contract this plugin is written for.
MSDPN_HOOK_VERSION = 2

CARD = ModelCard(
    name="example-unet",
    paper="none: the example plugin shipped with msdpn-models",
    summary="A three-level U-Net (width 16) with skip connections and a 3x3 depth head.",
    backbone="U-Net-3",
    defaults={"input_method": "proj-d", "width": 16, "depth_scale": 10.0},
    input_methods=INPUT_METHODS,
    channels={"rgb": 3, "proj-d": 4, "ref-d": 4},
    # what msdpn-bench reads instead of guessing: forward(rgb, depth) takes no sparse= and no
    # return_stages, and upsampling to each skip's own size makes every H and W work
    takes_sparse=False,
    stage_outputs=False,
    input_sizes=InputSizes(multiple=1, minimum=(1, 1)),
    notes=("ref-d: the output is ref-d plus the predicted residual (Eq. 5).",
           "rgb and proj-d: softplus keeps the output positive."),
)


@hookimpl
def msdpn_register_models(registry) -> None:
    """Add ``example-unet``; the class itself is the builder (its ``__init__`` is the config)."""
    registry.add("example-unet", ExampleUNet, CARD)
