"""Run configuration: typed sections, two presets, TOML/YAML files and ``--set`` overrides.

A :class:`RunConfig` is a frozen dataclass of settings and sections (:class:`DataConfig`,
:class:`OptimConfig`, :class:`LossConfig`, :class:`EvalConfig`, :class:`CompareConfig`);
``model_args`` is free-form: per model name, the builder's keyword arguments. The dataclass
defaults are the paper's settings (the ``paper`` preset).

Layers apply in order: a preset, then the dataset's protocol (:mod:`msdpn_bench.protocols`:
how the paper runs on KITTI, NCLT or indoor data), then a config file, then each
``--set key=value``:

- a config file's tables *merge* key by key into the preset (``[optim] lr = 3e-4`` changes the
  learning rate and nothing else);
- ``--set`` *replaces* the value its key names, whole: ``--set model_args={}`` empties the
  preset's builder arguments, ``--set model_args.msdpn.stages=2`` sets one of them, and a table
  given to a section (``--set 'optim={lr: 3e-4}'``) leaves its other keys at the paper's values.

Values are parsed as YAML scalars (``1e-4``, ``[96, 128]``, ``true``, ``null``). Unknown keys and
values of the wrong type are refused, naming the key and where it came from, so a typo never
silently does nothing.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml
from msdpn_core.errors import MsdpnError, one_line
from msdpn_core.inputs import INPUT_METHODS, InputMethod

from msdpn_bench.protocols import Protocol


class ConfigError(MsdpnError, ValueError):
    """A config file, preset name or override is invalid."""


# ---- sections ---------------------------------------------------------------------------------

def later(default: Any) -> Any:
    """A setting added after the first release: it enters a run's cache key only when it differs
    from ``default``, so that the runs earlier releases trained are still reused."""
    return field(default=default, metadata={"later": True})


@dataclass(frozen=True)
class DataConfig:
    """What the model sees: the views' size and crop, splits, scan dropout, augmentation."""

    size: tuple[int, int] = (228, 304)  # (H, W) the view resizes to (Table III's 228x304)
    crop: tuple[int, int, int, int] | Literal["kitti", "centre"] | None = None  # (top, left, h, w) before resizing
    train_split: str = "train"
    eval_split: str = "test"
    keep_ratio: float = 1.0  # scan dropout: share of beams kept
    dropout_mode: Literal["random", "decimate"] = "random"
    decimate_deg: float | None = later(None)  # "decimate": degrees between the beams kept
    dropout_bridge: bool = True  # ref-d joins the kept beams across dropped ones (concepts/reference-depth.md)
    augment: bool = True
    max_train_frames: int | None = None  # a fixed, seeded subset of the training split
    num_workers: int = 4
    include_flagged: bool = later(False)  # keep the frames the store flags (too few valid beams)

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


@dataclass(frozen=True)
class OptimConfig:
    """The paper's Sec. IV-B: Adam, the learning rate decayed after every epoch."""

    lr: float = 1e-4
    betas: tuple[float, float] = (0.9, 0.999)
    weight_decay: float = 1e-4
    lr_decay: float = 0.98  # multiplied into the learning rate after every epoch
    batch_size: int = 20  # the global batch, over all processes
    micro_batches: int = 1  # gradient accumulation: chunks per batch and process
    epochs: int = 30

    def __post_init__(self) -> None:
        for key in ("batch_size", "epochs", "micro_batches"):
            if getattr(self, key) < 1:
                raise ConfigError(f"optim.{key}: expected a positive integer, got {getattr(self, key)!r}")
        if self.batch_size % self.micro_batches:
            raise ConfigError(f"optim.batch_size {self.batch_size} is not a multiple of "
                              f"optim.micro_batches {self.micro_batches}")


@dataclass(frozen=True)
class LossConfig:
    """The training loss.

    ``kind``: ``"l1"`` is L_r (Eq. 4 or 5), ``"liao"`` L_r + L_c (Table I); ``"auto"``, the
    default, is the loss the model's own paper trains it with (its card's ``loss``: L_r + L_c for
    Liao et al., L_r for the others). ``stages``: ``"last"`` supervises the final output only,
    ``"all"`` adds an L1 term on every stage's output of a multi-stage model (docs/reproducing.md
    says why the default is ``"last"``).
    """

    kind: Literal["auto", "l1", "liao"] = "auto"
    stages: Literal["last", "all"] = later("last")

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


@dataclass(frozen=True)
class RunConfig:
    """One run's settings. The defaults are the paper's; see :func:`build_config`.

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
    compile: bool = later(False)  # torch.compile the network (its first steps compile it)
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
        """The loss this run trains with: ``loss.kind``, ``"auto"`` resolved through the model's
        card (``"liao"`` for Liao et al., ``"l1"`` for the others)."""
        if self.loss.kind != "auto":
            return self.loss.kind
        from msdpn_bench.models import card  # the registry, imported only when needed

        return card(self.model).loss

    @property
    def size(self) -> tuple[int, int]:
        """The view's ``(H, W)``."""
        return self.data.size

    def replace(self, **changes: Any) -> RunConfig:
        """A copy with top-level fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    def for_run(self, model: str, input_method: str) -> RunConfig:
        """This configuration for one model and input method of a comparison."""
        return self.replace(model=model, input_method=input_method)

    def to_dict(self) -> dict[str, Any]:
        """The settings as plain JSON types, sections as nested mappings (no ``preset``)."""
        return {f.name: _plain(getattr(self, f.name)) for f in dataclasses.fields(self) if f.name != "preset"}

    def to_json(self) -> str:
        """The full configuration as JSON (stored in every checkpoint)."""
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, text: str, preset_name: str = "paper") -> RunConfig:
        """Inverse of :meth:`to_json`: keys missing from an older run take the preset's value."""
        data = preset(preset_name).to_dict()
        merge(data, _legacy(json.loads(text)), "checkpoint config")
        return from_dict(data, "checkpoint config", preset_name)

    def training_identity(self) -> dict[str, Any]:
        """The settings a trained model depends on: not the comparison lists, not evaluation,
        only the arguments of its own model, and not the number of loader workers (the views
        draw augmentation from (seed, epoch, frame): workers do not change results).

        Laid out as the first releases laid it out, so that runs cached by them are reused:
        the loss is its kind alone while its other settings keep their defaults.
        """
        ident = {k: v for k, v in _identity(self).items() if k not in ("compare", "eval", "model_args")}
        ident["model_args"] = self.model_args_for(self.model)
        ident["data"].pop("num_workers")
        loss = {**ident["loss"], "kind": self.loss_kind}
        ident["loss"] = loss["kind"] if list(loss) == ["kind"] else loss
        return ident

    def key(self, dataset_identity: dict[str, Any]) -> str:
        """A hash of the training identity and the dataset: the cache key of a trained run."""
        blob = json.dumps({"config": self.training_identity(), "dataset": dataset_identity},
                          sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _identity(value: Any) -> Any:
    """:func:`_plain`, leaving out the :func:`later` settings that keep their defaults."""
    if not dataclasses.is_dataclass(value):
        return _plain(value)
    return {f.name: _identity(getattr(value, f.name)) for f in dataclasses.fields(value)
            if f.name != "preset" and not (f.metadata.get("later") and getattr(value, f.name) == f.default)}


def _plain(value: Any) -> Any:
    """Dataclasses, tuples and mappings as JSON types (dicts, lists)."""
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    return value


# ---- presets ----------------------------------------------------------------------------------

def _quick() -> RunConfig:
    # docs/reproducing.md explains these numbers: small enough for minutes on 2 CPU cores,
    # large enough that the laser's advantage over RGB alone is clear. From scratch and few
    # epochs: a larger step than the paper's 1e-4.
    return RunConfig(
        model_args={"msdpn": {"stages": 1}},
        weights=None,  # offline, and from scratch like the runs it is compared with in the docs
        data=DataConfig(size=(72, 96), max_train_frames=256, num_workers=0, augment=False),
        optim=OptimConfig(lr=1e-3, batch_size=8, epochs=3, lr_decay=0.9),
        compare=CompareConfig(models=("msdpn",), input_methods=INPUT_METHODS),
        preset="quick",
    )


#: Preset name -> configuration: ``paper`` (Sec. IV-B at 228x304), ``quick`` (minutes on a CPU).
PRESETS: dict[str, RunConfig] = {"paper": RunConfig(), "quick": _quick()}


def preset(name: str) -> RunConfig:
    """Preset ``name``."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return PRESETS[name]


# ---- files and overrides ----------------------------------------------------------------------

def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read a ``.toml``, ``.yaml`` or ``.yml`` config file into a mapping."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config file ({exc.strerror or exc})") from None
    try:
        if path.suffix == ".toml":
            data = tomllib.loads(text)
        elif path.suffix in (".yaml", ".yml"):
            data = yaml.safe_load(text) or {}
        else:
            raise ConfigError(f"{path}: config files must end in .toml, .yaml or .yml")
    except (tomllib.TOMLDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: not valid {path.suffix[1:].upper()}: {one_line(exc)}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections")
    return data


def _known_keys(path: list[str]) -> list[str] | None:
    """The keys allowed below ``path`` (``None``: free-form, as under ``model_args``)."""
    if not path:
        return [f.name for f in dataclasses.fields(RunConfig) if f.name != "preset"]
    if path[0] == "model_args":
        return None
    if len(path) == 1 and path[0] in SECTIONS:
        return [f.name for f in dataclasses.fields(SECTIONS[path[0]])]
    return None


def merge(base: dict[str, Any], update: Mapping[str, Any], source: str, prefix: str = "") -> None:
    """Merge ``update`` into ``base`` in place, table by table; refuses unknown keys."""
    path = prefix.rstrip(".").split(".") if prefix else []
    known = _known_keys(path)
    for key, value in update.items():
        dotted = f"{prefix}{key}"
        if known is not None and key not in known:
            raise ConfigError(f"{source}: unknown config key {dotted!r} (known here: {', '.join(sorted(known))})")
        if isinstance(base.get(key), dict) and isinstance(value, Mapping):
            merge(base[key], value, source, dotted + ".")
        else:
            base[key] = value


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"optim.lr=3e-4"`` -> ``(["optim", "lr"], 0.0003)``."""
    key, sep, raw = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {item!r}: expected key=value, e.g. optim.lr=3e-4")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError:
        value = raw
    return key.strip().split("."), value


def apply_override(data: dict[str, Any], item: str) -> None:
    """Apply one ``key=value`` to the mapping form of a configuration: the value replaces
    whatever the key held, whole (a table too)."""
    path, value = parse_override(item)
    source = f"--set {item}"
    node = data
    for depth, part in enumerate(path):
        known = _known_keys(path[:depth])
        if known is not None and part not in known:
            dotted = ".".join(path[:depth + 1])
            raise ConfigError(f"{source}: unknown config key {dotted!r} (known here: {', '.join(sorted(known))})")
        if depth == len(path) - 1:
            break
        if not isinstance(node.get(part), dict):
            node[part] = {}
        node = node[part]
    last = path[-1]
    if path[0] in SECTIONS and len(path) == 1:
        if not isinstance(value, Mapping):
            value = _legacy({last: value})[last]  # ``loss=liao`` is ``loss.kind=liao``
        if not isinstance(value, Mapping):
            raise ConfigError(f"{source}: {last} is a section; set its keys ({last}.KEY=VALUE) or give a table")
        merge(defaults := _plain(SECTIONS[last]()), value, source, f"{last}.")
        value = defaults
    node[last] = value


def _legacy(data: dict[str, Any]) -> dict[str, Any]:
    """Spellings of earlier releases in their current form: ``loss = "liao"`` (a string before
    the loss had a section) is ``loss.kind``."""
    if isinstance(data.get("loss"), str):
        data = {**data, "loss": {"kind": data["loss"]}}
    return data


def build_config(preset_name: str = "paper", config_file: str | Path | None = None,
                 overrides: tuple[str, ...] | list[str] = (), protocol: Protocol | None = None) -> RunConfig:
    """Preset, then the dataset's protocol (if given), then file, then overrides; validated."""
    data = preset(preset_name).to_dict()
    for item in protocol.overrides(preset_name) if protocol is not None else ():
        apply_override(data, item)
    if config_file is not None:
        merge(data, _legacy(read_config_file(config_file)), str(config_file))
    for item in overrides:
        apply_override(data, item)
    return from_dict(data, "configuration", preset_name)


# ---- from mappings to typed values ------------------------------------------------------------

def from_dict(data: Mapping[str, Any], source: str, preset_name: str = "paper") -> RunConfig:
    """A :class:`RunConfig` from its mapping form, every value checked against its field's type."""
    return _build(RunConfig, data, source, "", preset=preset_name)


def _build(cls: type, data: Mapping[str, Any], source: str, prefix: str, **extra: Any) -> Any:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: {prefix.rstrip('.')}: expected a table of settings, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.name not in extra]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ConfigError(f"{source}: unknown config key {prefix + unknown[0]!r} (known here: {', '.join(sorted(names))})")
    values = {name: _convert(data[name], hints[name], f"{prefix}{name}", source)
              for name in names if name in data}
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
        raise ConfigError(f"{key}: expected {_describe(hint)}, got {value!r}")
    if origin is Literal:
        if value in args:
            return value
        raise ConfigError(f"{key}: expected {_describe(hint)}, got {value!r}")
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key}: expected {_describe(hint)}, got {value!r}")
        items = args[:1] * len(value) if len(args) == 2 and args[1] is Ellipsis else args
        if len(items) != len(value):
            raise ConfigError(f"{key}: expected {_describe(hint)}, got {value!r}")
        return tuple(_convert(v, t, key, source) for v, t in zip(value, items, strict=True))
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key}: expected a table, got {value!r}")
        return {str(k): _convert(v, args[1], f"{key}.{k}", source) for k, v in value.items()}
    if hint is type(None):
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
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string",
             type(None): "null", dict: "a table"}
    return names.get(hint, getattr(hint, "__name__", str(hint)))
