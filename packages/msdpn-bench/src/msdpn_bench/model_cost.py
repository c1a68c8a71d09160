"""Params and multiply-accumulates of registered models, as in the paper's Table III.

Models are built on the ``meta`` device, so profiling even the ResNet-50 baselines allocates no
weights and computes nothing; the counts come from torch's FlopCounterMode
(:func:`msdpn_models.complexity.profile_model`). Each count is made once per process: tracing a
model costs about half a second, and a comparison or a dry run asks for the same ones again.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import msdpn_models
import torch
from msdpn_core.camera import size_text
from msdpn_models.complexity import executed_macs, profile_model
from msdpn_models.registry import default_registry

from msdpn_bench.run_models import card, check_input_size, create, default_input_method


@dataclass(frozen=True)
class ModelProfile:
    """``params`` and ``macs`` of ``model`` (with ``input_method``) at ``input_size`` (H, W)."""

    model: str
    input_method: str
    params: int
    macs: int
    input_size: tuple[int, int]
    backbone: str = ""

    def as_json(self) -> dict[str, Any]:
        """``{"model", "params", "macs", "input_size"}``: the ``--json`` record."""
        return {"model": self.model, "params": self.params, "macs": self.macs,
                "input_size": list(self.input_size)}


def profile(name: str, input_size: tuple[int, int] = (228, 304), input_method: str | None = None,
            args: dict[str, Any] | None = None) -> ModelProfile:
    """Profile one registered model at ``input_size`` ``(H, W)`` pixels, batch 1."""
    method = input_method or default_input_method(name)
    backbone, counts = _count(profile_model, name, input_size, method, args)
    return ModelProfile(name, method, int(counts.params), int(counts.macs), tuple(input_size),
                        backbone or card(name).backbone)


def executed(name: str, input_size: tuple[int, int] = (228, 304), input_method: str | None = None,
             args: dict[str, Any] | None = None) -> int:
    """The MACs one forward pass of a registered model executes at batch 1, the zeros of
    un-pooled maps skipped (:func:`msdpn_models.complexity.executed_macs`): the work a device's
    speed is compared with (``msdpn-bench profile --speed``), where :func:`profile` counts the
    paper's way."""
    method = input_method or default_input_method(name)
    return int(_count(executed_macs, name, input_size, method, args)[1])


#: The counts made so far, by counter, builder (a plugin re-registering a name builds another
#: network), model, size, input method and arguments.
_COUNTED: dict[tuple[Any, ...], tuple[str, Any]] = {}


def _count(counter: Callable[..., Any], name: str, input_size: tuple[int, int], method: str,
           args: dict[str, Any] | None) -> tuple[str, Any]:
    """``(backbone_of(model), counter(model, input_size, method))``, the model built on the
    ``meta`` device; made once per process for each key of :data:`_COUNTED`."""
    check_input_size(name, input_size)
    key = (counter, default_registry().entry(name).builder, name, tuple(input_size), method,
           json.dumps(args or {}, sort_keys=True, default=str))
    if key not in _COUNTED:
        with torch.device("meta"):
            model = create(name, method, args)
        try:
            counts = counter(model, input_size, method)
        except (RuntimeError, NotImplementedError):
            # a plugin whose forward cannot run on meta tensors: count on the CPU instead
            model = create(name, method, args)
            counts = counter(model, input_size, method)
        _COUNTED[key] = backbone_of(model), counts
    return _COUNTED[key]


def backbone_of(model: torch.nn.Module) -> str:
    """The paper's backbone notation from the model's ResNet encoders: ``"2xRes-18"``,
    ``"Res-50"``; ``""`` for a model without them (the card's text is used then)."""
    from msdpn_models.blocks.resnet import ResNetEncoder

    archs = [m.arch for m in model.modules() if isinstance(m, ResNetEncoder)]
    if not archs or len(set(archs)) > 1:
        return ""
    depth = archs[0].removeprefix("resnet")
    return f"Res-{depth}" if len(archs) == 1 else f"{len(archs)}xRes-{depth}"


def profile_many(names: list[str] | None = None, input_size: tuple[int, int] = (228, 304),
                 input_method: str | None = None, args: dict[str, Any] | None = None) -> list[ModelProfile]:
    """Profile ``names`` (default: every registered model) in registry order."""
    names = names or msdpn_models.list_models()
    for name in names:  # every name known before the first is profiled
        card(name)
    return [profile(n, input_size, input_method, args) for n in names]


def format_count(value: float | None, digits: int = 1) -> str:
    """``47378624 -> "47.4M"``, ``30.05e9 -> "30.0G"``; ``None`` -> ``"-"``."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    for factor, suffix in ((1e12, "T"), (1e9, "G"), (1e6, "M"), (1e3, "K")):
        if abs(value) >= factor:
            return f"{value / factor:.{digits}f}{suffix}"
    return f"{value:.0f}"


def profile_table(rows: list[ModelProfile]) -> str:
    """A Markdown table: Method, Backbone, Input, Params, FLOPs (MACs) with the paper's rounding."""
    size = size_text(rows[0].input_size) if rows else ""
    lines = [f"| Method | Backbone | Input | Params | FLOPs (MACs @ {size}) |", "|---|---|---|---:|---:|"]
    for r in rows:
        lines.append(f"| {r.model} | {r.backbone or '-'} | {r.input_method} | "
                     f"{format_count(r.params)} | {format_count(r.macs)} |")
    return "\n".join(lines) + "\n"
