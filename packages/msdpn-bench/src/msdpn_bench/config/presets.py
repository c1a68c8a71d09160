"""The named starting points of a configuration: ``paper`` (Sec. IV-B at 228x304) and ``quick``
(minutes on a CPU)."""

from __future__ import annotations

from msdpn_core.inputs import INPUT_METHODS

from msdpn_bench.config.schema import CompareConfig, ConfigError, DataConfig, OptimConfig, RunConfig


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


#: Preset name -> configuration.
PRESETS: dict[str, RunConfig] = {"paper": RunConfig(), "quick": _quick()}


def preset(name: str) -> RunConfig:
    """Preset ``name``."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return PRESETS[name]
