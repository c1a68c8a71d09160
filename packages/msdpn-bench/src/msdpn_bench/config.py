"""Run configuration: two presets (``paper``, ``quick``), TOML/YAML files, ``--set`` overrides.

A configuration is a nested mapping with fixed sections; ``model_args`` is free-form: per model
name, the builder's keyword arguments. Layers apply in order: preset, then a config file, then each
``--set key=value`` (values parsed as YAML scalars: ``1e-4``, ``[96, 128]``, ``true``, ``null``).
Unknown keys are refused, naming the key and the source, so a typo never silently does nothing.
"""

from __future__ import annotations

import copy
import hashlib
import json
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from msdpn_core.errors import MsdpnError


class ConfigError(MsdpnError, ValueError):
    """A config file, preset name or override is invalid."""


#: The paper's training settings (Sec. IV-B) at its input size (Table III's 228x304).
PAPER: dict[str, Any] = {
    "model": "msdpn",
    "model_args": {},          # per model name: the builder's keyword arguments
    "input_method": "ref-d",
    "seed": 0,
    "data": {
        "size": [228, 304],     # (H, W) the view resizes to
        "crop": None,           # (top, left, h, w) before resizing, e.g. KITTI's lower part
        "train_split": "train",
        "eval_split": "test",
        "keep_ratio": 1.0,      # scan dropout: share of beams kept
        "dropout_mode": "random",
        "dropout_bridge": True,  # ref-d joins the kept beams across dropped ones (concepts/reference-depth.md)
        "augment": True,
        "max_train_frames": None,  # a fixed, seeded subset of the training split
        "num_workers": 4,
    },
    "optim": {
        "lr": 1e-4,
        "betas": [0.9, 0.999],
        "weight_decay": 1e-4,
        "lr_decay": 0.98,       # multiplied into the learning rate after every epoch
        "batch_size": 20,       # the global batch, over all processes
        "micro_batches": 1,     # gradient accumulation: chunks per batch and process
        "epochs": 30,
    },
    "loss": "l1",              # loss_for(input_method, kind=...): "l1" (L_r) or "liao" (L_r + L_c)
    "weights": None,           # local torchvision ImageNet checkpoint(s): a path, or {arch: path}
    "device": "auto",          # "auto" (cuda when present), "cpu", "cuda", "cuda:1"
    "amp": "auto",             # "auto" (fp16 + GradScaler on CUDA), "off", "fp16", "bf16"
    "channels_last": "auto",   # "auto" (on CUDA), true, false
    "deterministic": True,
    "eval": {"batch_size": 8, "mode": "pixels"},
    "compare": {
        "models": ["liao", "ma-karaman", "msdpn"],
        "input_methods": ["proj-d", "ref-d"],
    },
}


def _quick() -> dict[str, Any]:
    cfg = copy.deepcopy(PAPER)
    cfg["model_args"] = {"msdpn": {"stages": 1}}
    # docs/reproducing.md explains these numbers: small enough for minutes on 2 CPU cores,
    # large enough that the laser's advantage over RGB alone is clear.
    cfg["data"].update(size=[72, 96], max_train_frames=256, num_workers=0, augment=False)
    # From scratch and few epochs: a larger step than the paper's 1e-4.
    cfg["optim"].update(lr=1e-3, batch_size=8, epochs=3, lr_decay=0.9)
    cfg["compare"] = {
        "models": ["msdpn"],
        "input_methods": ["rgb", "proj-d", "ref-d"],
    }
    return cfg


#: Preset name -> configuration.
PRESETS: dict[str, dict[str, Any]] = {"paper": PAPER, "quick": _quick()}


def preset(name: str) -> dict[str, Any]:
    """A fresh copy of preset ``name``."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return copy.deepcopy(PRESETS[name])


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
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"{path}: not valid {path.suffix[1:].upper()}: {first}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections")
    return data


def merge(base: dict[str, Any], update: dict[str, Any], source: str, prefix: str = "") -> None:
    """Merge ``update`` into ``base`` in place; keys must exist except under free-form maps."""
    for key, value in update.items():
        dotted = f"{prefix}{key}"
        free = prefix.startswith("model_args.")
        if key not in base and not free:
            known = ", ".join(sorted(base))
            raise ConfigError(f"{source}: unknown config key {dotted!r} (known here: {known})")
        if isinstance(base.get(key), dict) and isinstance(value, dict):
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


def apply_override(cfg: dict[str, Any], item: str) -> None:
    """Apply one ``key=value`` override to ``cfg`` in place."""
    path, value = parse_override(item)
    nested: Any = value
    for part in reversed(path):
        nested = {part: nested}
    merge(cfg, nested, f"--set {item}")


def build_config(preset_name: str = "paper", config_file: str | Path | None = None,
                 overrides: tuple[str, ...] | list[str] = ()) -> RunConfig:
    """Preset, then file, then overrides; validated."""
    cfg = preset(preset_name)
    if config_file is not None:
        merge(cfg, read_config_file(config_file), str(config_file))
    for item in overrides:
        apply_override(cfg, item)
    return RunConfig(cfg, preset_name)


@dataclass
class RunConfig:
    """A validated configuration (``data`` holds the nested mapping) and its preset's name."""

    data: dict[str, Any]
    preset: str = "paper"

    def __post_init__(self) -> None:
        self.validate()

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    def validate(self) -> None:
        """Refuse values no run could use, naming the key."""
        d, o = self.data["data"], self.data["optim"]
        if self.data["input_method"] not in ("rgb", "proj-d", "ref-d"):
            raise ConfigError(f"input_method: {self.data['input_method']!r} is not rgb, proj-d or ref-d")
        size = d["size"]
        if not (isinstance(size, list | tuple) and len(size) == 2 and all(int(s) > 0 for s in size)):
            raise ConfigError(f"data.size: expected [H, W] in pixels, got {size!r}")
        for key in ("batch_size", "epochs", "micro_batches"):
            if not isinstance(o[key], int) or o[key] < 1:
                raise ConfigError(f"optim.{key}: expected a positive integer, got {o[key]!r}")
        if o["batch_size"] % o["micro_batches"]:
            raise ConfigError(f"optim.batch_size {o['batch_size']} is not a multiple of "
                              f"optim.micro_batches {o['micro_batches']}")
        if not 0.0 < float(d["keep_ratio"]) <= 1.0:
            raise ConfigError(f"data.keep_ratio: expected (0, 1], got {d['keep_ratio']!r}")
        if not isinstance(d["dropout_bridge"], bool):
            raise ConfigError(f"data.dropout_bridge: expected true or false, got {d['dropout_bridge']!r}")
        if self.data["amp"] not in ("auto", "off", "fp16", "bf16"):
            raise ConfigError(f"amp: expected auto, off, fp16 or bf16, got {self.data['amp']!r}")
        if self.data["eval"]["mode"] not in ("pixels", "images"):
            raise ConfigError(f"eval.mode: expected pixels or images, got {self.data['eval']['mode']!r}")

    @property
    def model_args(self) -> dict[str, Any]:
        """Keyword arguments for the configured model's builder."""
        return dict(self.data["model_args"].get(self.data["model"], {}) or {})

    @property
    def size(self) -> tuple[int, int]:
        """The view's ``(H, W)``."""
        h, w = self.data["data"]["size"]
        return int(h), int(w)

    def for_run(self, model: str, input_method: str) -> RunConfig:
        """This configuration for one model and input method of a comparison."""
        cfg = copy.deepcopy(self.data)
        cfg["model"] = model
        cfg["input_method"] = input_method
        return RunConfig(cfg, self.preset)

    def training_identity(self) -> dict[str, Any]:
        """The settings a trained model depends on: not the comparison lists, not evaluation,
        and only the arguments of its own model; not the number of loader workers."""
        skip = ("compare", "eval", "model_args")
        ident = copy.deepcopy({k: v for k, v in self.data.items() if k not in skip})
        ident["model_args"] = self.model_args
        # the views draw augmentation from (seed, epoch, frame): workers do not change results
        ident["data"].pop("num_workers", None)
        return ident

    def key(self, dataset_identity: dict[str, Any]) -> str:
        """A hash of the training identity and the dataset: the cache key of a trained run."""
        blob = json.dumps({"config": self.training_identity(), "dataset": dataset_identity},
                          sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def to_json(self) -> str:
        """The full configuration as JSON (stored in every checkpoint)."""
        return json.dumps(self.data, sort_keys=True)

    @classmethod
    def from_json(cls, text: str, preset_name: str = "paper") -> RunConfig:
        """Inverse of :meth:`to_json`: keys missing from an older run take the preset's value."""
        cfg = preset(preset_name)
        merge(cfg, json.loads(text), "checkpoint config")
        return cls(cfg, preset_name)
