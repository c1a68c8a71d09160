"""Model cards: what a user needs to know about a registered model before creating it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from msdpn_core.inputs import INPUT_METHODS, InputMethod

#: The training losses of :mod:`msdpn_models.losses`: ``"l1"`` is L_r (Eq. 4 or 5), ``"liao"``
#: Liao et al.'s L_r + L_c.
LOSS_KINDS: tuple[str, ...] = ("l1", "liao")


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
        loss: the loss the model's own paper trains it with (one of :data:`LOSS_KINDS`);
            msdpn-bench trains it with that loss unless told otherwise.
        recipe: what the model's paper says about training, and what msdpn-bench does with it.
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
    loss: str = "l1"
    recipe: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        unknown = set(self.input_methods) - set(INPUT_METHODS)
        if unknown:
            raise ValueError(f"model card {self.name!r}: unknown input methods {sorted(unknown)}")
        if self.loss not in LOSS_KINDS:
            raise ValueError(f"model card {self.name!r}: loss {self.loss!r} is not one of {', '.join(LOSS_KINDS)}")
