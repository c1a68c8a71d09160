"""Run configuration: typed sections (:mod:`~msdpn_bench.config.schema`), two presets
(:mod:`~msdpn_bench.config.presets`), and the layers a configuration is built from: files,
``--set`` overrides and typed settings (:mod:`~msdpn_bench.config.loading`)."""

from msdpn_bench.config.loading import Settings, build_config, parse_override, read_config_file
from msdpn_bench.config.presets import PRESETS, preset
from msdpn_bench.config.schema import (
    SECTIONS,
    CompareConfig,
    ConfigError,
    DataConfig,
    EvalConfig,
    LossConfig,
    OptimConfig,
    RunConfig,
    from_dict,
)

__all__ = [
    "PRESETS",
    "SECTIONS",
    "CompareConfig",
    "ConfigError",
    "DataConfig",
    "EvalConfig",
    "LossConfig",
    "OptimConfig",
    "RunConfig",
    "Settings",
    "build_config",
    "from_dict",
    "parse_override",
    "preset",
    "read_config_file",
]
