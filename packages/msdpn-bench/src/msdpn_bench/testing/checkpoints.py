"""Checkpoints of untrained models: what ``msdpn-bench train`` writes, the weights as built."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from msdpn_bench.checkpoint import run_meta, save_checkpoint
from msdpn_bench.config import build_config
from msdpn_bench.run_models import build_model, default_input_method


def untrained_checkpoint(path: str | Path, *, model: str = "msdpn", input_method: str | None = None,
                         size: tuple[int, int] = (48, 64), model_args: dict[str, Any] | None = None,
                         depth_range: tuple[float, float] | None = (0.1, 10.0), preset: str = "quick",
                         seed: int = 0) -> Path:
    """Write a checkpoint of a freshly initialised registered model, with the metadata
    ``msdpn-bench train`` writes (:func:`msdpn_bench.checkpoint.run_meta`), so that predict,
    export, evaluate and :func:`msdpn_bench.checkpoint.restore` take it as a trained one.

    Args:
        path: the ``.safetensors`` file to write.
        model: a registered model (a plugin's too).
        input_method: ``"rgb"``, ``"proj-d"`` or ``"ref-d"``; default: the model's (proj-d
            where it takes it).
        size: ``(H, W)`` the model was "trained" at, which predict renders at.
        model_args: builder arguments, over the preset's for ``model``.
        depth_range: metres, what predictions are clamped to (``None``: at 0 only).
        preset: the configuration the run is recorded with (``"quick"`` or ``"paper"``).
        seed: torch's seed for the initial weights.

    Returns:
        ``path``.
    """
    method = input_method or default_input_method(model)
    base = build_config(preset, overrides=[f"data.size=[{size[0]}, {size[1]}]", "weights=null"])
    cfg = base.replace(model_args={**base.model_args, model: {**base.model_args_for(model), **(model_args or {})}})
    cfg = cfg.for_run(model, method)
    torch.manual_seed(seed)
    net = build_model(cfg)
    return save_checkpoint(path, model_state=net.state_dict(), meta=run_meta(cfg, None, depth_range))
