"""The run configuration's types: :class:`RunConfig` and its sections, and how a mapping of
settings (a config file's, a checkpoint's) becomes one, every value checked against its field.

A :class:`RunConfig` is plain, frozen data. Its dataclass defaults are the paper's settings (the
``paper`` preset); ``model_args`` is free-form: per model name, the builder's keyword arguments.
The loss may be ``"auto"``, the loss of the model's own paper: :meth:`RunConfig.resolved` (and
:meth:`RunConfig.for_run`, which builds the configuration of one run) replaces it by the kind the
model's card names, and a run's cache key (:meth:`RunConfig.key`) hashes that resolved value, so
the key is a function of the configuration alone.

The mapping is checked here rather than by a library: pydantic's lax mode takes ``1`` for
``true`` and its strict mode refuses YAML 1.1's ``1e-3`` (a string); dacite refuses that string
too and names no path for an unknown key; cattrs needs hooks for the unions of ``crop`` and
``weights``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from msdpn_core.errors import MsdpnError
from msdpn_core.inputs import InputMethod


class ConfigError(MsdpnError, ValueError):
    """A config file, preset name or override is invalid."""


# ---- sections ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class DataConfig:
    """What the model sees: the views' size and crop, splits, scan dropout, augmentation, and
    instead of the 2D scan, N lines of a multi-line LiDAR (``lines``, ``line_protocol``:
    docs/concepts/views.md)."""

    size: tuple[int, int] = (228, 304)  # (H, W) the view resizes to (Table III's 228x304)
    # (top, left, h, w) before resizing, or a preset (msdpn_data.render.CROP_PRESETS)
    crop: tuple[int, int, int, int] | Literal["kitti", "kitti-dc", "centre"] | None = None
    train_split: str = "train"
    eval_split: str = "test"
    keep_ratio: float = 1.0  # scan dropout: share of beams kept
    dropout_mode: Literal["random", "decimate"] = "random"
    decimate_deg: float | None = None  # "decimate": degrees between the beams kept
    dropout_bridge: bool = True  # ref-d joins the kept beams across dropped ones (concepts/reference-depth.md)
    augment: bool = True
    max_train_frames: int | None = None  # a fixed, seeded subset of the training split
    num_workers: int = 4
    include_flagged: bool = False  # keep the frames the store flags (too few valid beams)
    lines: int | None = None  # proj-d from N lines of the store's multi-line LiDAR; null: the 2D scan
    # which N (msdpn_core.lines.LINE_PROTOCOLS); null: rings, the true rings
    line_protocol: Literal["rings", "ognidc", "depthprompting", "pitch-bins"] | None = None

    def __post_init__(self) -> None:
        if min(self.size) < 1:
            raise ConfigError(f"data.size: expected [H, W] in pixels, got {list(self.size)}")
        if not 0.0 < self.keep_ratio <= 1.0:
            raise ConfigError(f"data.keep_ratio: expected (0, 1], got {self.keep_ratio!r}")
        if self.dropout_mode == "decimate" and not (self.decimate_deg and self.decimate_deg > 0):
            raise ConfigError(f"data.decimate_deg: the decimate dropout mode needs a positive angle in "
                              f"degrees, got {self.decimate_deg!r}")
        if self.max_train_frames is not None and self.max_train_frames < 1:
            raise ConfigError(f"data.max_train_frames: expected a positive integer or null, got {self.max_train_frames}")
        if self.num_workers < 0:
            raise ConfigError(f"data.num_workers: expected 0 or more, got {self.num_workers}")
        if self.lines is not None and self.lines < 1:
            raise ConfigError(f"data.lines: expected a positive number of lines or null, got {self.lines}")
        if self.line_protocol is not None and self.lines is None:
            raise ConfigError(f"data.line_protocol: {self.line_protocol!r} chooses which of data.lines to keep; "
                              "set data.lines too")


@dataclass(frozen=True)
class OptimConfig:
    """The paper's Sec. IV-B: Adam, the learning rate decayed after every epoch.

    ``schedule`` (:mod:`msdpn_bench.schedule`): ``"epoch"``, the paper's, multiplies the rate by
    ``lr_decay`` after every epoch; ``"wsd"`` warms up linearly over ``warmup_steps``, holds
    ``lr``, then decays it to near zero over the last ``cooldown`` share of the run's steps
    (Hägele et al. 2024; ``lr_decay`` unused); ``cooldown = 0`` is its stable phase alone, what
    the cooldowns of a learning curve's budgets branch from.
    """

    lr: float = 1e-4
    betas: tuple[float, float] = (0.9, 0.999)
    weight_decay: float = 1e-4
    lr_decay: float = 0.98  # "epoch": multiplied into the learning rate after every epoch
    schedule: Literal["epoch", "wsd"] = "epoch"
    warmup_steps: int = 50  # "wsd": steps of the linear warmup
    cooldown: float = 0.2  # "wsd": the share of the run's steps, at its end, over which lr decays (0: none)
    batch_size: int = 20  # the global batch, over all processes
    micro_batches: int = 1  # gradient accumulation: chunks per batch and process
    epochs: int = 30
    # stop after this many steps, mid-epoch if need be, instead of after `epochs` (a learning
    # curve's run): such a run's cache key leaves out how far it trains, so a longer one resumes it
    steps: int | None = None

    def __post_init__(self) -> None:
        for key in ("batch_size", "epochs", "micro_batches"):
            if getattr(self, key) < 1:
                raise ConfigError(f"optim.{key}: expected a positive integer, got {getattr(self, key)!r}")
        if self.steps is not None and self.steps < 1:
            raise ConfigError(f"optim.steps: expected a positive integer or null, got {self.steps!r}")
        if self.warmup_steps < 0:
            raise ConfigError(f"optim.warmup_steps: expected 0 or more, got {self.warmup_steps}")
        if not 0.0 <= self.cooldown < 1.0:
            raise ConfigError(f"optim.cooldown: expected a share of the steps in [0, 1), got {self.cooldown!r}")
        if self.batch_size % self.micro_batches:
            raise ConfigError(f"optim.batch_size {self.batch_size} is not a multiple of "
                              f"optim.micro_batches {self.micro_batches}")


@dataclass(frozen=True)
class LossConfig:
    """The training loss.

    ``kind``: ``"l1"`` is L_r (Eq. 4 or 5), ``"liao"`` L_r + L_c (Table I); ``"auto"``, the
    default, is the loss the model's own paper trains it with (its card's ``loss``: L_r + L_c for
    Liao et al., L_r for the others), resolved when a run's configuration is built
    (:meth:`RunConfig.resolved`). ``stages``: ``"last"`` supervises the final output only,
    ``"all"`` adds an L1 term (Eq. 4 or 5) on every earlier stage's output of a multi-stage
    model, each stage weighted 1 like the last (docs/reproducing.md says why the default is
    ``"last"``).
    """

    kind: Literal["auto", "l1", "liao"] = "auto"
    stages: Literal["last", "all"] = "last"


@dataclass(frozen=True)
class EvalConfig:
    """How evaluation batches and pools its metrics (``pixels``: the paper's formula)."""

    batch_size: int = 8
    mode: Literal["pixels", "images"] = "pixels"

    def __post_init__(self) -> None:
        if self.batch_size < 1:
            raise ConfigError(f"eval.batch_size: expected a positive integer, got {self.batch_size}")


@dataclass(frozen=True)
class CompareConfig:
    """The rows of ``msdpn-bench compare`` by default: models x input methods."""

    models: tuple[str, ...] = ("liao", "ma-karaman", "msdpn")
    input_methods: tuple[InputMethod, ...] = ("proj-d", "ref-d")


#: The sections of a run configuration, by key.
SECTIONS: dict[str, type] = {"data": DataConfig, "optim": OptimConfig, "loss": LossConfig,
                             "eval": EvalConfig, "compare": CompareConfig}
#: Settings that change how a run is computed, not what it learns: left out of its cache key
#: (the views draw augmentation from (seed, epoch, frame), so loader workers change nothing).
NOT_TRAINING = ("compare", "eval")


@dataclass(frozen=True)
class RunConfig:
    """One run's settings. The defaults are the paper's; see :func:`msdpn_bench.config.build_config`.

    ``preset`` names the preset the configuration was built from; it is not a setting.
    """

    model: str = "msdpn"
    model_args: dict[str, dict[str, Any]] = field(default_factory=dict)  # per model: builder kwargs
    input_method: InputMethod = "ref-d"
    seed: int = 0
    data: DataConfig = DataConfig()
    optim: OptimConfig = OptimConfig()
    loss: LossConfig = LossConfig()
    # ImageNet encoders: "imagenet" (torchvision's, through torch's hub cache), a local
    # checkpoint, {arch: path}, or null (from scratch); the paper is silent (docs/reproducing.md)
    weights: str | dict[str, str] | None = "imagenet"
    device: str = "auto"  # "auto" (cuda when present), "cpu", "cuda", "cuda:1"
    # mixed precision: "auto" is bf16 on a GPU that has it, else fp16 + GradScaler on CUDA, off on
    # CPU; "bf16" autocasts on CPU too; "fp16" needs CUDA
    amp: Literal["auto", "off", "fp16", "bf16"] = "auto"
    # "auto": on CUDA only; on CPU channels-last weights make the transposed convolutions' weight
    # copies about 3x slower
    channels_last: bool | Literal["auto"] = "auto"
    compile: bool = False  # torch.compile the network (its first steps compile it)
    deterministic: bool = True
    eval: EvalConfig = EvalConfig()
    compare: CompareConfig = CompareConfig()
    preset: str = field(default="paper", compare=False)

    def __post_init__(self) -> None:
        if self.seed < 0:
            raise ConfigError(f"seed: expected a non-negative integer, got {self.seed}")

    @property
    def builder_args(self) -> dict[str, Any]:
        """Keyword arguments for the configured model's builder (a copy)."""
        return self.model_args_for(self.model)

    def model_args_for(self, model: str) -> dict[str, Any]:
        """The builder arguments ``model_args`` gives ``model`` (a copy)."""
        return dict(self.model_args.get(model) or {})

    @property
    def loss_kind(self) -> str:
        """The loss this run trains with, ``"l1"`` or ``"liao"``; refuses an unresolved
        ``"auto"`` (:meth:`resolved` resolves it)."""
        if self.loss.kind == "auto":
            raise ConfigError(f"loss.kind: 'auto' is not resolved for model {self.model!r}; "
                              "RunConfig.resolved() or for_run() resolves it")
        return self.loss.kind

    @property
    def size(self) -> tuple[int, int]:
        """The view's ``(H, W)``."""
        return self.data.size

    def replace(self, **changes: Any) -> RunConfig:
        """A copy with top-level fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    def resolved(self) -> RunConfig:
        """This configuration with ``loss.kind`` ``"auto"`` replaced by the loss the model's card
        names: what a run of it trains with, and what its cache key hashes."""
        if self.loss.kind != "auto":
            return self
        import msdpn_models  # the card, read once when a run's configuration is built

        try:
            kind = msdpn_models.get_card(self.model).loss
        except msdpn_models.UnknownModelError as exc:
            raise ConfigError(str(exc).strip("'\"")) from None
        return self.replace(loss=dataclasses.replace(self.loss, kind=kind))

    def for_run(self, model: str, input_method: str) -> RunConfig:
        """The configuration of one run of a comparison: this one for ``model`` and
        ``input_method``, its loss resolved for that model."""
        return self.replace(model=model, input_method=input_method).resolved()

    def to_dict(self) -> dict[str, Any]:
        """The settings as plain JSON types, sections as nested mappings (no ``preset``)."""
        return {f.name: plain(getattr(self, f.name)) for f in dataclasses.fields(self) if f.name != "preset"}

    def to_json(self) -> str:
        """The full configuration as JSON (stored in every checkpoint)."""
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, text: str, preset_name: str = "paper") -> RunConfig:
        """Inverse of :meth:`to_json`; ``preset_name`` is the preset it says it came from."""
        return from_dict(json.loads(text), "checkpoint config", preset_name)

    def training_identity(self) -> dict[str, Any]:
        """The settings a trained model depends on: every setting but the comparison lists,
        evaluation and the number of loader workers, only its own model's arguments, and only
        its schedule's settings (the ``"epoch"`` schedule's identity, and so its key, is what it
        was before ``"wsd"`` existed). A run that stops after ``optim.steps`` leaves out how far it
        trains (its steps and epochs) under the ``"epoch"`` schedule, and under ``"wsd"``'s
        stable phase alone (``optim.cooldown = 0``): the learning rate does not depend on the
        total, so its first steps are those of any longer run, which resumes it. A ``"wsd"``
        run's cooldown depends on its steps, which it keeps."""
        ident = {k: v for k, v in self.to_dict().items() if k not in NOT_TRAINING}
        ident["model_args"] = self.model_args_for(self.model)
        ident["data"].pop("num_workers")
        if self.data.lines is None:  # the 2D scan: the key is what it was before lines existed
            del ident["data"]["lines"], ident["data"]["line_protocol"]
        ident["loss"]["kind"] = self.loss_kind  # refuses an unresolved "auto"
        optim = ident["optim"]
        for key in ("warmup_steps", "cooldown", "schedule") if self.optim.schedule == "epoch" else ("lr_decay",):
            del optim[key]
        if self.optim.steps is None:
            del optim["steps"]
        elif self.optim.schedule == "epoch" or not self.optim.cooldown:
            del optim["epochs"], optim["steps"]
        else:
            del optim["epochs"]
        return ident

    def key(self, dataset_identity: dict[str, Any]) -> str:
        """A hash of the training identity and the dataset: the cache key of a trained run."""
        blob = json.dumps({"config": self.training_identity(), "dataset": dataset_identity},
                          sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def plain(value: Any) -> Any:
    """Dataclasses, tuples and mappings as JSON types (dicts, lists)."""
    if dataclasses.is_dataclass(value):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple | list):
        return [plain(v) for v in value]
    if isinstance(value, Mapping):
        return {k: plain(v) for k, v in value.items()}
    return value


def known_keys(path: list[str]) -> list[str] | None:
    """The keys allowed below ``path`` (``None``: free-form, as under ``model_args``)."""
    if not path:
        return [f.name for f in dataclasses.fields(RunConfig) if f.name != "preset"]
    if path[0] == "model_args":
        return None
    if len(path) == 1 and path[0] in SECTIONS:
        return [f.name for f in dataclasses.fields(SECTIONS[path[0]])]
    return None


# ---- from mappings to typed values ------------------------------------------------------------

def from_dict(data: Mapping[str, Any], source: str, preset_name: str = "paper") -> RunConfig:
    """A :class:`RunConfig` from its mapping form, every value checked against its field's type;
    ``source`` (a file, ``"configuration"``) names where it came from in errors."""
    return _build(RunConfig, data, source, "", preset=preset_name)


def _build(cls: type, data: Mapping[str, Any], source: str, prefix: str, **extra: Any) -> Any:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: {prefix.rstrip('.')}: expected a table of settings, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.name not in extra]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ConfigError(f"{source}: unknown config key {prefix + unknown[0]!r} (known here: {', '.join(sorted(names))})")
    values = {name: _convert(data[name], hints[name], f"{prefix}{name}", source) for name in names if name in data}
    return cls(**values, **extra)


def _convert(value: Any, hint: Any, key: str, source: str) -> Any:
    """``value`` as the type ``hint`` describes, or :class:`ConfigError` naming ``key``."""
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, source, key + ".")
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        for option in sorted(args, key=lambda a: a is str):  # a string is the last resort
            try:
                return _convert(value, option, key, source)
            except ConfigError:
                continue
    elif origin is Literal:
        if value in args:
            return value
    elif origin is tuple:
        items = args[:1] * len(value) if isinstance(value, list | tuple) and args[-1] is Ellipsis else args
        if isinstance(value, list | tuple) and len(items) == len(value):
            return tuple(_convert(v, t, key, source) for v, t in zip(value, items, strict=True))
    elif origin is dict:
        if isinstance(value, Mapping):
            return {str(k): _convert(v, args[1], f"{key}.{k}", source) for k, v in value.items()}
    elif hint is type(None):
        if value is None:
            return None
    elif hint is bool:
        if isinstance(value, bool):
            return value
    elif hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif hint is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):  # YAML 1.1 reads 1e-3 (no dot) as a string
            try:
                return float(value)
            except ValueError:
                pass
    elif hint is str:
        if isinstance(value, str):
            return value
    elif hint is Any:
        return value
    raise ConfigError(f"{key}: expected {_describe(hint)}, got {value!r}")


def _describe(hint: Any) -> str:
    """A type as a user reads it: ``true or false``, ``[H, W]``, ``one of 'l1', 'liao'``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in args)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_describe(args[0])}"
        plural = {int: "integers", float: "numbers", str: "strings"}
        return f"a list of {len(args)} {plural.get(args[0], _describe(args[0]))}"
    if origin is dict:
        return "a table"
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string",
             type(None): "null"}
    return names.get(hint, getattr(hint, "__name__", str(hint)))
