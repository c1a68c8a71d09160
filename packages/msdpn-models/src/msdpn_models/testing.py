"""Conformance checks for model plugins: run :func:`check_model` in your own test suite.

::

    from msdpn_models.testing import check_model

    def test_my_net_conforms():
        check_model("my-net", sizes=((32, 40), (29, 43)), config={"width": 8})

It checks, for each input method, what msdpn-bench relies on: output shape ``(B, 1, H, W)`` at
every size (including sizes that are not multiples of 32) and at the smallest size the card
accepts, finite outputs, gradients reaching every parameter, the ref-d residual rule, that the
card tells the truth about ``sparse=`` and ``return_stages``, and export to TorchScript
(``torch.jit.trace``) and ONNX (legacy exporter, dynamic batch/height/width, checked with
onnxruntime against PyTorch).
The export checks need the ``testing`` extra (``pip install msdpn-models[testing]``).
"""

from __future__ import annotations

import copy
import fnmatch
import io
import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import torch
from msdpn_core.errors import one_line
from msdpn_core.inputs import INPUT_METHODS
from torch import nn

from msdpn_models.cards import ModelCard
from msdpn_models.registry import card_of, create_model, get_card

#: Default input sizes (H, W): one multiple of 16 and two odd sizes; for a card that accepts
#: fewer sizes, each is rounded up to the next it accepts (:meth:`InputSizes.fit`).
DEFAULT_SIZES: tuple[tuple[int, int], ...] = ((64, 80), (57, 83), (45, 61))


@dataclass(frozen=True)
class MethodReport:
    """What :func:`check_model` verified for one input method.

    Attributes:
        input_method: ``"rgb"``, ``"proj-d"`` or ``"ref-d"``.
        sizes: the (H, W) input sizes checked.
        parameters: number of trainable parameter tensors, all of which got a gradient
            (apart from those matched by ``unused_parameters``).
        torchscript_error: max |traced - eager| over the sizes, metres; None if not checked.
        onnx_error: max |onnxruntime - eager| over the sizes, metres; None if not checked.
    """

    input_method: str
    sizes: tuple[tuple[int, int], ...]
    parameters: int
    torchscript_error: float | None
    onnx_error: float | None


@dataclass(frozen=True)
class ConformanceReport:
    """The result of :func:`check_model`: one :class:`MethodReport` per input method."""

    model: str
    methods: tuple[MethodReport, ...]


def check_model(
    model_or_name: str | nn.Module,
    *,
    input_methods: Iterable[str] | None = None,
    sizes: Iterable[tuple[int, int]] = DEFAULT_SIZES,
    batch: int = 2,
    config: Mapping[str, Any] | None = None,
    unused_parameters: Iterable[str] = (),
    zero_residual: Callable[[nn.Module], None] | None = None,
    torchscript: bool = True,
    onnx: bool = True,
    rtol: float = 1e-3,
    atol: float = 1e-4,
    seed: int = 0,
    card: ModelCard | None = None,
) -> ConformanceReport:
    """Check that a model honours the msdpn model contract.

    Args:
        model_or_name: a registered name (the model is built with :func:`create_model` for
            each input method) or a module (it is deep-copied, never changed). A module is
            checked for one input method: ``input_methods`` if it names exactly one, else its
            ``input_method`` attribute.
        input_methods: default: every method on the model's card.
        sizes: (H, W) input sizes; the first is the one traced and exported. Each must be one
            the card accepts (``card.input_sizes``); the default ones are rounded up to such.
        batch: batch size B of the inputs (the ONNX graph is also run at B = 1).
        config: extra keyword arguments for :func:`create_model`.
        unused_parameters: ``fnmatch`` patterns of parameter names that legitimately get no
            gradient.
        zero_residual: makes a copy of a ref-d model predict a zero residual; default: zero
            every parameter (a network of convolutions, BN and ReLU then outputs 0). The
            zeroed model must return its ref-d input exactly (Eq. 5).
        torchscript: check ``torch.jit.trace`` at ``sizes[0]`` and the traced model at every size.
        onnx: check ``torch.onnx.export(dynamo=False)`` with dynamic axes, run by onnxruntime
            at every size.
        rtol: relative tolerance of the export comparisons.
        atol: absolute tolerance of the export comparisons, metres.
        seed: seed of the random inputs.
        card: the card a module is checked against; default: the one it was built with
            (:func:`~msdpn_models.registry.card_of`), or none for a module built otherwise (the
            card's checks are then skipped). A registered name is checked against its own card.

    Inputs are rgb ``(B, 3, H, W)`` uniform in [0, 1] and depth ``(B, 1, H, W)`` in metres:
    5 % of pixels in [1, 10] m for proj-d, [1, 10] m below the top quarter for ref-d; ``None``
    for rgb (and zeros must give the same output, as msdpn_data's views pass zeros).

    Returns:
        The :class:`ConformanceReport`.

    Raises:
        AssertionError: the first check that failed, as ``check_model(<model> [<method>]): ...``.
        ValueError: ``sizes`` is empty or holds a size the card does not accept.
    """
    unused = tuple(unused_parameters)
    config = dict(config or {})
    if isinstance(model_or_name, str):
        name = model_or_name
        card = get_card(name)
        methods = tuple(input_methods or card.input_methods)
        models = ((m, create_model(name, **{**config, "input_method": m})) for m in methods)
    else:
        card = card or card_of(model_or_name)
        name = type(model_or_name).__name__
        methods = tuple(input_methods or (getattr(model_or_name, "input_method", None),))
        if len(methods) != 1 or methods[0] not in INPUT_METHODS:
            raise ValueError(
                f"check_model({name}): pass input_methods=(one of {INPUT_METHODS}) for a module "
                "without an input_method attribute"
            )
        models = iter([(methods[0], copy.deepcopy(model_or_name))])
    sizes = _sizes(name, sizes, card)

    reports = []
    for method, model in models:
        checker = _Checker(f"{name} [{method}]", model, method, batch, seed, rtol, atol)
        checker.forward_shapes(sizes if card is None else (*sizes, card.input_sizes.fit((1, 1))))
        n_params = checker.gradients(sizes[0], unused)
        if method == "ref-d":
            checker.residual(sizes[0], zero_residual or _zero_parameters)
        if card is not None:
            checker.sparse(sizes[0], card.takes_sparse)
            checker.stages(sizes[0], card.stage_outputs)
        ts_error = checker.torchscript(sizes) if torchscript else None
        onnx_error = checker.onnx(sizes) if onnx else None
        reports.append(MethodReport(method, sizes, n_params, ts_error, onnx_error))
    return ConformanceReport(name, tuple(reports))


def _sizes(name: str, sizes: Iterable[tuple[int, int]], card: ModelCard | None) -> tuple[tuple[int, int], ...]:
    """``sizes`` as (H, W) ints; the default ones fitted to the card, any other it refuses an error."""
    default = sizes is DEFAULT_SIZES
    sizes = tuple((int(h), int(w)) for h, w in sizes)
    if not sizes:
        raise ValueError("check_model: sizes is empty")
    if card is None:
        return sizes
    if default:
        return tuple(dict.fromkeys(card.input_sizes.fit(s) for s in sizes))
    for size in sizes:
        problem = card.input_sizes.problem(size)
        if problem:
            raise ValueError(f"check_model({name}): size {size[0]}x{size[1]} is not one its card accepts "
                             f"({problem}; the card says {card.input_sizes})")
    return sizes


class _Positional(nn.Module):
    """Calls the model with positional inputs only: the legacy ONNX exporter fills a forward's
    keyword parameters (``**extra``, keyword-only flags) with defaults, by position."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.model(*inputs)


def _zero_parameters(model: nn.Module) -> None:
    with torch.no_grad():
        for p in model.parameters():
            p.zero_()


class _Checker:
    """The checks on one model built for one input method."""

    def __init__(self, label: str, model: nn.Module, method: str, batch: int, seed: int,
                 rtol: float, atol: float) -> None:
        self.label, self.model, self.method = label, model, method
        self.batch, self.seed, self.rtol, self.atol = batch, seed, rtol, atol

    def fail(self, message: str) -> AssertionError:
        return AssertionError(f"check_model({self.label}): {message}")

    def inputs(self, size: tuple[int, int], batch: int | None = None) -> tuple[torch.Tensor, ...]:
        """(rgb,) or (rgb, depth) for this input method, the same for the same size."""
        b, (h, w) = batch or self.batch, size
        gen = torch.Generator().manual_seed(self.seed + 1000 * h + w)
        rgb = torch.rand(b, 3, h, w, generator=gen)
        if self.method == "rgb":
            return (rgb,)
        depth = 1.0 + 9.0 * torch.rand(b, 1, h, w, generator=gen)
        if self.method == "proj-d":
            depth = depth * (torch.rand(b, 1, h, w, generator=gen) < 0.05)
        else:
            depth[:, :, : h // 4] = 0.0  # ref-d has no value above the scan's horizon
        return rgb, depth

    def run(self, model: Callable[..., Any], inputs: tuple[torch.Tensor, ...], what: str) -> torch.Tensor:
        try:
            out = model(*inputs)
        except Exception as exc:
            raise self.fail(f"{what} raised {one_line(exc, with_type=True)}") from exc
        if not isinstance(out, torch.Tensor):
            raise self.fail(f"{what} returned {type(out).__name__}, not a tensor")
        b, _, h, w = inputs[0].shape
        if tuple(out.shape) != (b, 1, h, w):
            raise self.fail(
                f"{what}: output shape {tuple(out.shape)} at input {h}x{w}, expected {(b, 1, h, w)}"
            )
        if not out.is_floating_point():
            raise self.fail(f"{what}: output dtype {out.dtype} is not floating point")
        if not torch.isfinite(out).all():
            raise self.fail(f"{what}: output has {int((~torch.isfinite(out)).sum())} non-finite values")
        return out

    def eager(self, size: tuple[int, int], batch: int | None = None) -> torch.Tensor:
        self.model.eval()
        with torch.no_grad():
            return self.run(self.model, self.inputs(size, batch), f"forward at {size[0]}x{size[1]}")

    def forward_shapes(self, sizes: tuple[tuple[int, int], ...]) -> None:
        for size in sizes:
            out = self.eager(size)
            if self.method == "rgb":
                rgb = self.inputs(size)[0]
                zeros = torch.zeros_like(rgb[:, :1])
                with torch.no_grad():
                    again = self.run(self.model, (rgb, zeros), "forward(rgb, zeros)")
                if not torch.allclose(out, again):
                    raise self.fail("an rgb model must ignore its depth input (zeros changed the output)")

    def gradients(self, size: tuple[int, int], unused: tuple[str, ...]) -> int:
        model = self.model
        model.train()
        model.zero_grad(set_to_none=True)
        out = self.run(model, self.inputs(size), f"forward in train mode at {size[0]}x{size[1]}")
        target = torch.rand(out.shape, generator=torch.Generator().manual_seed(self.seed)) * 10.0
        (out - target).abs().mean().backward()
        params = [(n, p) for n, p in model.named_parameters() if p.requires_grad]
        if not params:
            raise self.fail("has no trainable parameters")
        expected = [(n, p) for n, p in params if not any(fnmatch.fnmatch(n, pat) for pat in unused)]
        missing = [n for n, p in expected if p.grad is None]
        if missing:
            raise self.fail(
                f"{len(missing)} parameter(s) get no gradient from the output: "
                f"{', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''} "
                "(pass unused_parameters=[...] if that is intended)"
            )
        grads = [p.grad for _, p in params if p.grad is not None]
        if not all(torch.isfinite(g).all() for g in grads):
            raise self.fail("non-finite gradients")
        if not any(g.abs().sum() > 0 for g in grads):
            raise self.fail("every gradient is zero: nothing flows from the output to the parameters")
        model.zero_grad(set_to_none=True)
        return len(params)

    def residual(self, size: tuple[int, int], zero_residual: Callable[[nn.Module], None]) -> None:
        zeroed = copy.deepcopy(self.model).eval()
        zero_residual(zeroed)
        inputs = self.inputs(size)
        with torch.no_grad():
            out = self.run(zeroed, inputs, "forward with a zero residual")
        error = float((out - inputs[1]).abs().max())
        if error > self.atol:
            raise self.fail(
                f"with its residual zeroed a ref-d model must return ref-d (Eq. 5: output = "
                f"ref-d + residual), but max |output - ref-d| = {error:.3g} m"
            )

    def sparse(self, size: tuple[int, int], takes_sparse: bool) -> None:
        """The card's ``takes_sparse``: such a model's output follows ``sparse=``; any other's
        does not (or its forward refuses the keyword)."""
        self.model.eval()
        inputs = self.inputs(size)
        b, _, h, w = inputs[0].shape
        gen = torch.Generator().manual_seed(self.seed + 7)
        hits = [(1.0 + 9.0 * torch.rand(b, 1, h, w, generator=gen)) * (torch.rand(b, 1, h, w, generator=gen) < 0.2)
                for _ in range(2)]
        with torch.no_grad():
            if takes_sparse:
                one, two = (self.run(lambda *x, s=s: self.model(*x, sparse=s), inputs,
                                     "its card says takes_sparse=True, but forward(..., sparse=hits)")
                            for s in hits)
                if torch.allclose(one, two):
                    raise self.fail("its card says takes_sparse=True, but the output does not change with sparse=")
                return
            try:
                given = self.model(*inputs, sparse=hits[0])
            except TypeError:
                return  # it does not take the keyword, and msdpn-bench does not pass it
            plain = self.run(self.model, inputs, "forward")
            if not isinstance(given, torch.Tensor) or not torch.allclose(given, plain):
                raise self.fail("its card says takes_sparse=False, but the output changes with sparse=: "
                                "set takes_sparse=True so that msdpn-bench passes it")

    def stages(self, size: tuple[int, int], stage_outputs: bool) -> None:
        """The card's ``stage_outputs``: ``return_stages=True`` gives every stage's prediction,
        the last one the output; a model whose card says otherwise returns no list with it."""
        self.model.eval()
        inputs = self.inputs(size)
        with torch.no_grad():
            plain = self.run(self.model, inputs, "forward")
            try:
                out = self.model(*inputs, return_stages=True)
            except TypeError as exc:
                if stage_outputs:
                    raise self.fail(f"its card says stage_outputs=True, but forward(..., return_stages=True) "
                                    f"raised {one_line(exc, with_type=True)}") from exc
                return
        if not isinstance(out, (list, tuple)):
            if stage_outputs:
                raise self.fail("its card says stage_outputs=True, but forward(..., return_stages=True) "
                                f"returned {type(out).__name__}, not a list of every stage's prediction")
            return
        if not stage_outputs:
            raise self.fail("forward(..., return_stages=True) returns a list: set stage_outputs=True on its card "
                            "so that msdpn-bench's loss.stages='all' supervises every stage")
        for i, stage in enumerate(out):
            self.run(lambda *_, t=stage: t, inputs, f"stage {i + 1} of {len(out)}")
        if not torch.allclose(out[-1], plain):
            raise self.fail("the last of forward(..., return_stages=True) is not the output")

    def torchscript(self, sizes: tuple[tuple[int, int], ...]) -> float:
        self.model.eval()
        try:
            with warnings.catch_warnings(), torch.no_grad():
                warnings.simplefilter("ignore")  # TracerWarnings: the sizes below are the test
                traced = torch.jit.trace(self.model, self.inputs(sizes[0]), check_trace=False)
        except Exception as exc:
            raise self.fail(f"torch.jit.trace failed: {one_line(exc, with_type=True)}") from exc
        worst = 0.0
        for size in sizes:
            with torch.no_grad():
                got = self.run(traced, self.inputs(size), f"TorchScript at {size[0]}x{size[1]}")
            worst = max(worst, self.compare(got, self.eager(size), f"TorchScript at {size[0]}x{size[1]}"))
        return worst

    def onnx(self, sizes: tuple[tuple[int, int], ...]) -> float:
        try:
            import onnx
            import onnxruntime
        except ImportError as exc:
            raise ImportError(
                "check_model's ONNX check needs onnx and onnxruntime: "
                "pip install 'msdpn-models[testing]' (or pass onnx=False)"
            ) from exc
        names = ["rgb"] if self.method == "rgb" else ["rgb", "depth"]
        axes = {n: {0: "batch", 2: "height", 3: "width"} for n in [*names, "output"]}
        buffer = io.BytesIO()
        self.model.eval()
        try:
            with warnings.catch_warnings(), torch.no_grad():
                warnings.simplefilter("ignore")
                torch.onnx.export(_Positional(self.model), self.inputs(sizes[0]), buffer, dynamo=False,
                                  input_names=names, output_names=["output"],
                                  dynamic_axes=axes, opset_version=17)
            onnx.checker.check_model(onnx.load_from_string(buffer.getvalue()))
        except Exception as exc:
            raise self.fail(f"ONNX export failed: {one_line(exc, with_type=True)}") from exc
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = torch.get_num_threads()
        session = onnxruntime.InferenceSession(buffer.getvalue(), options,
                                               providers=["CPUExecutionProvider"])

        def run_onnx(*inputs: torch.Tensor) -> torch.Tensor:
            feed = {n: t.numpy() for n, t in zip(names, inputs, strict=True)}
            return torch.from_numpy(session.run(None, feed)[0])

        worst = 0.0
        for size, batch in [*((s, self.batch) for s in sizes), (sizes[0], 1)]:
            what = f"ONNX (onnxruntime) at batch {batch}, {size[0]}x{size[1]}"
            got = self.run(run_onnx, self.inputs(size, batch), what)
            worst = max(worst, self.compare(got, self.eager(size, batch), what))
        return worst

    def compare(self, got: torch.Tensor, want: torch.Tensor, what: str) -> float:
        error = float((got - want).abs().max())
        if not torch.allclose(got, want, rtol=self.rtol, atol=self.atol):
            raise self.fail(f"{what} differs from eager PyTorch by up to {error:.3g} m")
        return error
