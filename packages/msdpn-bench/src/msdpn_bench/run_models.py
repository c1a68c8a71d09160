"""The bench's side of the model API: look up, build from a config, feed a batch, compute the loss.

Every call into the registry goes through :func:`registry_errors`, the one place where its
errors (an unknown model, with its "did you mean" hint; a bad builder argument) become
:class:`BenchModelError`, a :class:`~msdpn_core.errors.MsdpnError` the CLI prints as one line.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import msdpn_models
import torch
from msdpn_core.camera import size_text
from msdpn_core.errors import MsdpnError, one_line
from msdpn_models.cards import ModelCard
from msdpn_models.losses import loss_for
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from msdpn_bench.config import RunConfig

#: Input method a model is used with by default, the first its card lists.
PREFERRED_METHODS: tuple[str, ...] = ("proj-d", "ref-d", "rgb")
#: ``loss(net, args, kwargs, batch) -> scalar``: runs the network and compares with ``batch``.
LossFn = Callable[[nn.Module, tuple, dict, dict], torch.Tensor]


class BenchModelError(MsdpnError, ValueError):
    """A model name, builder argument, input method or weights file the registry refuses."""


@contextlib.contextmanager
def registry_errors(context: str = "") -> Iterator[None]:
    """Turn the registry's errors into :class:`BenchModelError`, its message (and hints) kept,
    prefixed by ``context`` when given."""
    try:
        yield
    except msdpn_models.UnknownModelError as exc:
        raise BenchModelError(str(exc)) from None
    except msdpn_models.RegistryError as exc:
        raise BenchModelError(f"{context}{exc}") from None


def card(name: str) -> ModelCard:
    """The model card of registered model ``name``."""
    with registry_errors():
        return msdpn_models.get_card(name)


def default_input_method(name: str) -> str:
    """The first of proj-d, ref-d, rgb that the model's card lists (what profiling and bare
    weights default to: the paper's Table III counts the 4-channel, laser models)."""
    methods = card(name).input_methods
    return next(m for m in PREFERRED_METHODS if m in methods)


def check_input_method(name: str, input_method: str) -> None:
    """Refuse an input method that model ``name``'s card does not list."""
    methods = card(name).input_methods
    if input_method not in methods:
        raise BenchModelError(f"model {name!r} does not take input method {input_method!r} "
                              f"(it takes {', '.join(methods)})")


def create(name: str, input_method: str, args: dict[str, Any] | None = None) -> nn.Module:
    """``msdpn_models.create_model``, with registry errors and the builder's own refusals
    (``ValueError``, ``TypeError``) as one-line user errors."""
    context = f"model {name!r} with input method {input_method!r}: "
    try:
        with registry_errors(context):
            return msdpn_models.create_model(name, input_method=input_method, **(args or {}))
    except (TypeError, ValueError) as exc:
        if isinstance(exc, MsdpnError):
            raise
        raise BenchModelError(context + one_line(exc)) from None


#: torch.nn.init's random fills, which building a network calls for every layer.
_RANDOM_INITS = ("uniform_", "normal_", "trunc_normal_", "kaiming_uniform_", "kaiming_normal_",
                 "xavier_uniform_", "xavier_normal_", "orthogonal_", "sparse_")


def create_to_fill(name: str, input_method: str, args: dict[str, Any] | None = None) -> nn.Module:
    """:func:`create` without drawing the initial weights, for a state dict that fills every
    parameter and buffer the model saves (a checkpoint's, loaded strictly): a 2-stage MSDPN builds
    in 0.02 s instead of 0.3. A buffer that a model draws at random and does not save (no
    built-in model has one) is left as allocated. torch.nn.init's fills are swapped out for the
    process while the model is built: not to be called while another thread builds a model."""
    saved = {fill: getattr(nn.init, fill) for fill in _RANDOM_INITS}
    try:
        for fill in saved:
            setattr(nn.init, fill, _left_as_allocated)
        return create(name, input_method, args)
    finally:
        for fill, function in saved.items():
            setattr(nn.init, fill, function)


def _left_as_allocated(tensor: torch.Tensor, *args: Any, **kwargs: Any) -> torch.Tensor:
    return tensor


def build_model(cfg: RunConfig) -> nn.Module:
    """The run's model, freshly initialised (seed torch first for a repeatable init); a
    ``data.size`` its card does not accept is refused first."""
    check_input_size(cfg.model, cfg.size, "data.size")
    return create(cfg.model, cfg.input_method, cfg.builder_args)


def load_backbone_weights(model: nn.Module, weights: str | Path | dict[str, str]) -> bool:
    """Fill the model's ResNet encoder(s) with torchvision ImageNet weights
    (:func:`msdpn_models.pretrained.load_imagenet_encoders`).

    Args:
        weights: ``"imagenet"`` (torchvision's checkpoints, through torch's hub cache), one local
            checkpoint for every encoder, or ``{arch: "imagenet" | path}`` (e.g.
            ``{"resnet18": ..., "resnet50": ...}``) so one config serves models of either depth.

    Returns:
        False when ``weights`` is ``"imagenet"`` (the paper preset's default) and the model has
        no ResNet encoder: a plugin's network keeps its own initialisation. A checkpoint given
        for such a model is refused.
    """
    from msdpn_models.blocks.resnet import ResNetEncoder
    from msdpn_models.pretrained import PretrainedWeightsError, load_imagenet_encoders

    if weights == "imagenet" and not any(isinstance(m, ResNetEncoder) for m in model.modules()):
        return False
    try:
        load_imagenet_encoders(model, weights)
    except PretrainedWeightsError as exc:
        raise BenchModelError(f"weights: {exc}") from None
    return True


def describe(name: str, args: dict[str, Any]) -> str:
    """The method's label in tables: the name, with any builder arguments, ``"msdpn (stages=1)"``."""
    if not args:
        return name
    return name + " (" + ", ".join(f"{k}={v}" for k, v in sorted(args.items())) + ")"


def model_card(model: nn.Module) -> ModelCard | None:
    """The card of a module the registry built (:func:`msdpn_models.card_of`), through the
    wrappers training puts around it (DDP, ``torch.compile``); ``None`` for a module built
    otherwise."""
    while model is not None:
        found = msdpn_models.card_of(model)
        if found is not None:
            return found
        inner = model.module if isinstance(model, DistributedDataParallel) else getattr(model, "_orig_mod", None)
        model = inner if isinstance(inner, nn.Module) else None
    return None


def accepts_sparse(model: nn.Module) -> bool:
    """True when ``model``'s card says its forward reads ``sparse=`` (``ModelCard.takes_sparse``);
    a module without a card is given none."""
    found = model_card(model)
    return bool(found and found.takes_sparse)


def returns_stages(model: nn.Module) -> bool:
    """True when ``model``'s card says ``return_stages=True`` gives every stage's prediction
    (``ModelCard.stage_outputs``)."""
    found = model_card(model)
    return bool(found and found.stage_outputs)


def check_input_size(name: str, size: tuple[int, int], what: str = "input size") -> None:
    """Refuse an input ``size`` ``(H, W)`` that model ``name``'s card does not accept
    (``ModelCard.input_sizes``), naming ``what`` set it."""
    sizes = card(name).input_sizes
    problem = sizes.problem(tuple(size))
    if problem:
        h, w = sizes.fit(tuple(size))
        raise BenchModelError(f"{what} {size_text(size)}: model {name!r} does not take it ({problem}); "
                              f"it takes {sizes}, e.g. {size_text((h, w))}")


def model_inputs(batch: dict[str, Any], input_method: str, device: torch.device,
                 channels_last: bool = False, sparse: bool = True) -> tuple[tuple, dict, dict]:
    """(positional args, keyword args, targets) for ``model(rgb, depth, sparse=proj_d)``, on ``device``.

    ``batch["rgb"]`` is the views' ``(B, 3, H, W)`` uint8 (or float already in ``[0, 1]``): it is
    copied as it is, a quarter of float32's bytes, and made float32 in ``[0, 1]`` on the device.
    ``depth``, ``proj_d`` and the targets ``gt`` and ``mask`` are ``(B, 1, H, W)`` (float32
    metres; ``mask`` bool). Copies do not block (they overlap the step when the loader pins its
    batches). ``rgb`` models get no depth; ``sparse`` (the projected hits CSPN re-imposes) is
    passed when the model takes it (:func:`accepts_sparse`).
    """
    fmt = torch.channels_last if channels_last else torch.contiguous_format

    def move(key: str) -> torch.Tensor:
        return batch[key].to(device, non_blocking=True).contiguous(memory_format=fmt)

    rgb = move("rgb")
    if not rgb.is_floating_point():
        rgb = rgb.mul(1 / 255)  # float32 in [0, 1], the memory format kept (the models normalise it)
    depth = None if input_method == "rgb" else move("depth")
    kwargs = {"sparse": move("proj_d")} if sparse else {}
    targets = {"gt": move("gt"), "mask": move("mask")}
    return (rgb, depth), kwargs, targets


def clamp_depth(pred: torch.Tensor, depth_range: tuple[float, float] | None) -> torch.Tensor:
    """A prediction as msdpn-bench reports it at inference (``evaluate``, ``predict``, ``export``):
    clamped to the valid depth range ``(low, high)`` metres of the dataset the model was trained
    on, so that no depth is negative (ref-d plus a residual can be) or beyond what the sensor
    measures; with no range known, clamped at 0. Training sees the raw output."""
    if depth_range is None:
        return pred.clamp_min(0.0)
    low, high = depth_range
    return pred.clamp(float(low), float(high))


def make_loss(cfg: RunConfig) -> LossFn:
    """The input method's loss, ``loss_for(input_method, kind=cfg.loss_kind)``, around a forward
    (an ``"auto"`` loss resolved for the configured model).

    ``"l1"`` is Eq. 4 (rgb, proj-d) or Eq. 5 against the ref-d input; ``"liao"`` adds the bin
    classification term and needs a model with a bin head (``return_logits``, ``bin_centres``).
    With ``loss.stages="all"`` every stage's prediction of a multi-stage model (one whose card
    says ``stage_outputs``: :func:`returns_stages`) adds its own L1 term (Eq. 4 or 5); a one-stage model has only its
    output to supervise.
    """
    cfg = cfg.resolved()
    method, kind = cfg.input_method, cfg.loss_kind
    try:
        criterion = loss_for(method, kind=kind)
        stage_l1 = loss_for(method, kind="l1")
    except (ValueError, KeyError) as exc:
        raise BenchModelError(f"loss {kind!r}: {exc}") from None
    every_stage = cfg.loss.stages == "all"

    def loss(net: nn.Module, args: tuple, kwargs: dict, targets: dict) -> torch.Tensor:
        reference = args[1] if method == "ref-d" else None
        flags = {"return_stages": True} if every_stage and returns_stages(net) else {}
        if kind == "liao":
            out, logits = net(*args, return_logits=True, **flags, **kwargs)
            centres = getattr(net, "module", net).bin_centres
            *earlier, pred = out if flags else [out]
            total = criterion(pred.float(), targets["gt"], reference, logits=logits.float(), centres=centres)
        else:
            out = net(*args, **flags, **kwargs)
            *earlier, pred = out if flags else [out]
            total = criterion(pred.float(), targets["gt"], reference)
        for stage in earlier:
            total = total + stage_l1(stage.float(), targets["gt"], reference)
        return total

    return loss
