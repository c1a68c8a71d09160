"""From a run configuration and a dataset to the views that train and evaluate it."""

from __future__ import annotations

import math

from msdpn_data.handle import DatasetHandle
from msdpn_data.views import AugmentConfig, DepthView, DropoutConfig, RenderSpec

from msdpn_bench.config import RunConfig


def dropout_config(cfg: RunConfig, keep_ratio: float | None = None) -> DropoutConfig:
    """The run's scan dropout, optionally with another keep ratio (the dropout sweep)."""
    d = cfg.data
    ratio = float(d.keep_ratio if keep_ratio is None else keep_ratio)
    increment = math.radians(d.decimate_deg) if d.dropout_mode == "decimate" else None
    return DropoutConfig(mode=d.dropout_mode, keep_ratio=ratio, target_increment=increment, seed=cfg.seed,
                         bridge=d.dropout_bridge)


def render_spec(cfg: RunConfig, *, train: bool, dropout: DropoutConfig | None = None,
                lines: int | None = None, line_protocol: str | None = None) -> RenderSpec:
    """What the run's frames are rendered with: its input method, size, crop, seed and lines;
    augmented if ``train`` and the run augments; ``dropout`` (default: the run's,
    :func:`dropout_config`); ``lines`` and ``line_protocol`` instead of the run's (the lines
    sweep evaluates a run on N lines)."""
    if lines is None:
        lines, line_protocol = cfg.data.lines, cfg.data.line_protocol
    return RenderSpec(
        input_method=cfg.input_method, size=cfg.size, crop=cfg.data.crop, dropout=dropout or dropout_config(cfg),
        augment=AugmentConfig() if (train and cfg.data.augment) else None, seed=cfg.seed,
        lines=lines, line_protocol=line_protocol,
    )


def view(cfg: RunConfig, dataset: DatasetHandle, split: str, *, train: bool,
         dropout: DropoutConfig | None = None, lines: int | None = None,
         line_protocol: str | None = None) -> DepthView:
    """The view of ``split`` the run trains (``train=True``: augmented) or evaluates on
    (:func:`render_spec`'s arguments)."""
    spec = render_spec(cfg, train=train, dropout=dropout, lines=lines, line_protocol=line_protocol)
    return DepthView(dataset, split=split, spec=spec, include_flagged=cfg.data.include_flagged)
