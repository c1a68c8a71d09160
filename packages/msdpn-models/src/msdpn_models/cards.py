"""Model cards: what a user needs to know about a registered model before creating it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from msdpn_core.inputs import INPUT_METHODS, InputMethod


@dataclass(frozen=True)
class ModelCard:
    """Facts about one model, shown by ``msdpn-bench plugins`` and in the docs.

    Attributes:
        name: the registry name, e.g. ``"msdpn"``.
        paper: the reference, e.g. ``"Lim, Gil and Myung, IROS 2020"``.
        summary: one sentence on the architecture.
        backbone: e.g. ``"2xRes-18"``, as in the paper's tables.
        defaults: the default keyword arguments of the builder.
        input_methods: the input methods it accepts (a subset of :data:`INPUT_METHODS`).
        channels: input channels for each input method, e.g. ``{"rgb": 3, "proj-d": 4}``.
        paper_params: params the paper reports, if any.
        paper_macs: multiply-accumulates the paper reports (its "FLOPs"), if any, at 228x304.
        notes: choices made where the paper is silent.
    """

    name: str
    paper: str
    summary: str
    backbone: str = ""
    defaults: dict[str, Any] = field(default_factory=dict)
    input_methods: tuple[InputMethod, ...] = INPUT_METHODS
    channels: dict[str, int] = field(default_factory=lambda: {"rgb": 3, "proj-d": 4, "ref-d": 4})
    paper_params: float | None = None
    paper_macs: float | None = None
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        unknown = set(self.input_methods) - set(INPUT_METHODS)
        if unknown:
            raise ValueError(f"model card {self.name!r}: unknown input methods {sorted(unknown)}")
