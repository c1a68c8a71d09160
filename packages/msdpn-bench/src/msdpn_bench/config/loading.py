"""Building a configuration from its layers: a preset, the dataset's protocol, a TOML/YAML file,
``--set key=value`` overrides, then a command's own flags.

- a config file's tables *merge* key by key into the preset (``[optim] lr = 3e-4`` changes the
  learning rate and nothing else);
- ``--set`` *replaces* the value its key names, whole: ``--set model_args={}`` empties the
  preset's builder arguments, ``--set model_args.msdpn.stages=2`` sets one of them, and a table
  given to a section (``--set 'optim={lr: 3e-4}'``) leaves its other keys at the paper's values.
  The loss section has a main key: ``--set loss=liao`` is ``--set loss.kind=liao``;
- a protocol's settings and a command's flags are :data:`Settings`: typed values under dotted
  keys, each replacing its key's value as ``--set`` does, with no text to parse.

``--set`` values are parsed as YAML scalars (``1e-4``, ``[96, 128]``, ``true``, ``null``). Unknown
keys and values of the wrong type are refused, naming the key and where it came from, so a typo
never silently does nothing.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml
from msdpn_core.errors import one_line

from msdpn_bench.config.presets import preset
from msdpn_bench.config.schema import SECTIONS, ConfigError, RunConfig, from_dict, known_keys, plain

if TYPE_CHECKING:
    from msdpn_bench.protocols import Protocol

#: A partial configuration: dotted keys (``"data.size"``) and the typed values they take.
Settings = Mapping[str, Any]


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


def merge(base: dict[str, Any], update: Mapping[str, Any], source: str, prefix: str = "") -> None:
    """Merge ``update`` into ``base`` in place, table by table; refuses unknown keys."""
    path = prefix.rstrip(".").split(".") if prefix else []
    known = known_keys(path)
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


def replace_value(data: dict[str, Any], path: Sequence[str], value: Any, source: str) -> None:
    """Set ``path`` of the mapping form of a configuration to ``value``, whole (a table too)."""
    node = data
    for depth, part in enumerate(path):
        known = known_keys(list(path[:depth]))
        if known is not None and part not in known:
            dotted = ".".join(path[:depth + 1])
            raise ConfigError(f"{source}: unknown config key {dotted!r} (known here: {', '.join(sorted(known))})")
        if depth == len(path) - 1:
            break
        if not isinstance(node.get(part), dict):
            node[part] = {}
        node = node[part]
    last = path[-1]
    if len(path) == 1 and last in SECTIONS:
        if last == "loss" and isinstance(value, str):
            value = {"kind": value}  # the loss section's main key
        if not isinstance(value, Mapping):
            raise ConfigError(f"{source}: {last} is a section; set its keys ({last}.KEY=VALUE) or give a table")
        merge(defaults := plain(SECTIONS[last]()), value, source, f"{last}.")
        value = defaults
    node[last] = plain(value)


def apply_settings(data: dict[str, Any], settings: Settings, source: str) -> None:
    """Apply :data:`Settings` to the mapping form of a configuration, key by key."""
    for key, value in settings.items():
        replace_value(data, key.split("."), value, f"{source} ({key})")


def build_config(preset_name: str = "paper", config_file: str | Path | None = None,
                 overrides: Sequence[str] = (), protocol: Protocol | None = None,
                 settings: Settings | None = None, *, start: Settings | None = None) -> RunConfig:
    """The preset, ``start`` (a caller's own defaults), the dataset's protocol (if given), the
    file, the ``--set`` overrides, then ``settings`` (a command's flags); validated.

    The loss may stay ``"auto"``: a comparison's base configuration serves several models, and
    :meth:`RunConfig.for_run` resolves it for each.
    """
    data = preset(preset_name).to_dict()
    apply_settings(data, start or {}, "settings")
    if protocol is not None:
        apply_settings(data, protocol.settings(preset_name), f"the {protocol.name} protocol")
    if config_file is not None:
        merge(data, read_config_file(config_file), str(config_file))
    for item in overrides:
        path, value = parse_override(item)
        replace_value(data, path, value, f"--set {item}")
    apply_settings(data, settings or {}, "flags")
    return from_dict(data, "configuration", preset_name)
