"""Checkpoints of untrained MSDPN models: what ``msdpn-bench train`` writes, weights as built."""

from __future__ import annotations

from pathlib import Path

import torch
from msdpn_bench.checkpoint import save_checkpoint
from msdpn_bench.config import build_config
from msdpn_bench.models import create


def untrained_checkpoint(path: Path, size: tuple[int, int], stages: int = 2, input_method: str = "ref-d",
                         depth_range: tuple[float, float] = (0.1, 10.0), seed: int = 0) -> Path:
    """Write an MSDPN checkpoint of ``stages`` stages rendering at ``size``, initialised with
    ``seed``; returns ``path``.

    Args:
        path: the ``.safetensors`` file.
        size: ``(H, W)`` the model predicts at.
        stages: MSDPN's stages.
        input_method: ``"rgb"``, ``"proj-d"`` or ``"ref-d"``.
        depth_range: metres, what predictions are clamped to.
        seed: torch's seed for the initial weights.
    """
    cfg = build_config("quick", overrides=["model=msdpn", f"input_method={input_method}",
                                           f"data.size=[{size[0]}, {size[1]}]",
                                           f"model_args.msdpn.stages={stages}"]).for_run("msdpn", input_method)
    torch.manual_seed(seed)
    model = create("msdpn", input_method, cfg.builder_args)
    return save_checkpoint(path, model_state=model.state_dict(), meta={
        "model": "msdpn", "model_args": cfg.builder_args, "input_method": input_method, "preset": "quick",
        "config": cfg.to_dict(), "depth_range": list(depth_range)})
