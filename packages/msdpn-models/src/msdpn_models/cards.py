"""Model cards: what a user needs to know about a registered model before creating it."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from msdpn_core.inputs import INPUT_METHODS, InputMethod

#: The training losses of :mod:`msdpn_models.losses`: ``"l1"`` is L_r (Eq. 4 or 5), ``"liao"``
#: Liao et al.'s L_r + L_c.
LOSS_KINDS: tuple[str, ...] = ("l1", "liao")


@dataclass(frozen=True)
class InputSizes:
    """The input sizes ``(H, W)`` a model accepts: each side at least its ``minimum`` and a
    multiple of ``multiple`` (a network that halves its input five times without resizing back,
    say, needs multiples of 32).

    Attributes:
        multiple: pixels; every accepted height and width is a multiple of it (1: any).
        minimum: ``(H, W)`` pixels, the smallest accepted height and width.
    """

    multiple: int = 1
    minimum: tuple[int, int] = (1, 1)

    def __post_init__(self) -> None:
        if not (isinstance(self.multiple, int) and self.multiple >= 1):
            raise ValueError(f"InputSizes.multiple must be a whole number >= 1, got {self.multiple!r}")
        if len(self.minimum) != 2 or not all(isinstance(m, int) and m >= 1 for m in self.minimum):
            raise ValueError(f"InputSizes.minimum must be (H, W) whole pixels >= 1, got {self.minimum!r}")

    def problem(self, size: tuple[int, int]) -> str | None:
        """Why ``size`` ``(H, W)`` is refused, as a phrase (``"width 100 is not a multiple of
        32"``), or ``None`` when it is accepted."""
        for side, value, least in zip(("height", "width"), size, self.minimum, strict=True):
            if value < least:
                return f"{side} {value} is below the minimum {least}"
            if value % self.multiple:
                return f"{side} {value} is not a multiple of {self.multiple}"
        return None

    def accepts(self, size: tuple[int, int]) -> bool:
        """True when ``size`` ``(H, W)`` is an accepted input size."""
        return self.problem(size) is None

    def fit(self, size: tuple[int, int]) -> tuple[int, int]:
        """The smallest accepted ``(H, W)`` at least as large as ``size`` on each side."""
        m = self.multiple
        return tuple(-(-max(v, least) // m) * m for v, least in zip(size, self.minimum, strict=True))  # type: ignore[return-value]

    def __str__(self) -> str:
        parts = [f"multiples of {self.multiple}"] if self.multiple > 1 else []
        if self.minimum != (1, 1):
            parts.append(f"at least {self.minimum[0]}x{self.minimum[1]} (HxW)")
        return ", ".join(parts) or "any size"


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
        takes_sparse: its forward reads the keyword ``sparse``, ``(B, 1, H, W)`` metres, the
            projected laser hits whatever the input method (CSPN re-imposes them); msdpn-bench
            passes it only to such a model.
        stage_outputs: ``forward(..., return_stages=True)`` returns the list of every stage's
            ``(B, 1, H, W)`` prediction, the last one the output; msdpn-bench's
            ``loss.stages="all"`` supervises each of them only for such a model.
        input_sizes: the input sizes ``(H, W)`` it accepts (:class:`InputSizes`); msdpn-bench
            refuses a run, a profile or a prediction at any other.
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
    takes_sparse: bool = False
    stage_outputs: bool = False
    input_sizes: InputSizes = field(default_factory=InputSizes)

    def __post_init__(self) -> None:
        unknown = set(self.input_methods) - set(INPUT_METHODS)
        if unknown:
            raise ValueError(f"model card {self.name!r}: unknown input methods {sorted(unknown)}")
        for flag in ("takes_sparse", "stage_outputs"):
            if not isinstance(getattr(self, flag), bool):
                raise ValueError(f"model card {self.name!r}: {flag} must be True or False, got {getattr(self, flag)!r}")
        if not isinstance(self.input_sizes, InputSizes):
            raise ValueError(f"model card {self.name!r}: input_sizes must be a msdpn_models.InputSizes, "
                             f"got {type(self.input_sizes).__name__}")
        if self.loss not in LOSS_KINDS:
            raise ValueError(f"model card {self.name!r}: loss {self.loss!r} is not one of {', '.join(LOSS_KINDS)}")
