"""A :class:`~msdpn_bench.predict.predictor.Predictor` from a checkpoint, an ONNX export or a
registered model's bare weights."""

from __future__ import annotations

import dataclasses
import pickle
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from msdpn_core.errors import MsdpnError, one_line
from safetensors import SafetensorError, safe_open

from msdpn_bench.checkpoint import Checkpoint, load_model_state, restore
from msdpn_bench.config import DataConfig, RunConfig
from msdpn_bench.predict.frames import PredictError
from msdpn_bench.predict.onnx_runtime import OnnxModel
from msdpn_bench.predict.precision import PRECISIONS, Chooser, bf16_missing
from msdpn_bench.predict.predictor import Predictor
from msdpn_bench.run_models import card, create, default_input_method


def resolve_device(device: str | torch.device) -> torch.device:
    """``"auto"``: CUDA when available, else the CPU; otherwise ``device`` as given."""
    if str(device) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        return torch.device(device)
    except (RuntimeError, TypeError):
        raise PredictError(f"unknown device {device!r}; use cpu, cuda, cuda:N or auto") from None


def load_predictor(checkpoint: str | Path | None = None, onnx: str | Path | None = None, *,
                   device: str | torch.device = "cpu", size: tuple[int, int] | None = None,
                   precision: str | None = None, log: Callable[[str], None] | None = None) -> Predictor:
    """The :class:`Predictor` of an ``msdpn-bench train`` checkpoint, or of an ONNX file written
    by ``msdpn-bench export`` (run with onnxruntime): exactly one of the two.

    Args:
        checkpoint: a ``.safetensors`` checkpoint.
        onnx: an exported ``.onnx`` file (fp32, or INT8 from ``--quantize int8``); its metadata
            gives the model's input method, size, crop and depth range.
        device: ``"cpu"``, ``"cuda"`` (``"cuda:N"``) or ``"auto"``.
        size: render at ``(H, W)`` instead of the training size.
        precision: ``"fp32"``, ``"bf16"``, ``"int8"`` or ``"auto"``: chosen by measurement on the
            first frames (:mod:`~msdpn_bench.predict.precision`); ``None``: as the weights are
            (fp32 for a checkpoint, an ONNX file's own); ``log`` hears ``auto``'s choice.
    """
    if (checkpoint is None) == (onnx is None):
        raise PredictError("load_predictor: pass either checkpoint= or onnx= (one of them)")
    if checkpoint is not None:
        return with_precision(predictor_from_checkpoint(checkpoint, size, device), precision, log)
    model = OnnxModel(onnx, device)  # "auto": where onnxruntime has CUDA, whatever torch has
    meta = model.meta
    crop = tuple(meta["crop"]) if isinstance(meta["crop"], list) else meta["crop"]
    cfg = RunConfig(model=meta["model"], input_method=meta["input_method"],
                    model_args={meta["model"]: dict(meta.get("model_args") or {})},
                    data=DataConfig(size=tuple(size or meta["size"]), crop=crop))
    rng = meta.get("depth_range")
    predictor = Predictor(model, cfg, str(onnx), (float(rng[0]), float(rng[1])) if rng else None,
                          trained_size=tuple(meta["size"]))
    return with_precision(predictor, precision, log)


def predictor_from_checkpoint(path: str | Path, size: tuple[int, int] | None = None,
                              device: str | torch.device = "cpu") -> Predictor:
    """The model of an ``msdpn-bench train`` checkpoint (:func:`msdpn_bench.checkpoint.restore`)
    on ``device``, rendering at its training size (or ``size``)."""
    dev = resolve_device(device)
    restored = restore(path)
    cfg = restored.config
    if size is not None:
        cfg = cfg.replace(data=dataclasses.replace(cfg.data, size=tuple(size)))
    return _on(Predictor(restored.model, cfg, str(path), restored.depth_range,
                         trained_size=tuple(restored.config.size)), dev)


def predictor_from_weights(name: str, weights: str | Path, input_method: str | None,
                           size: tuple[int, int] | None, model_args: dict[str, Any] | None = None,
                           default_size: tuple[int, int] | None = None,
                           device: str | torch.device = "cpu") -> Predictor:
    """A registered model filled from a state dict file (``.safetensors``, or a ``.pt``/``.pth``
    read with ``torch.load(weights_only=True)``) on ``device``; renders at ``size`` or
    ``default_size``. Bare weights record no depth range: predictions are clamped at 0 only.

    ``input_method`` defaults to the model's (proj-d where it takes it).
    """
    card(name)  # an unknown model fails before any file is read
    dev = resolve_device(device)
    input_method = input_method or default_input_method(name)
    state = _read_state_dict(Path(weights))
    model = create(name, input_method, model_args)
    load_model_state(model, Checkpoint({"model": name}, state), weights,
                     built={"model": name, "model_args": dict(model_args or {}), "input_method": input_method})
    cfg = RunConfig(model=name, input_method=input_method, model_args={name: dict(model_args or {})},
                    data=DataConfig(size=tuple(size or default_size or (228, 304))))
    return _on(Predictor(model.eval(), cfg, str(weights)), dev)


def _read_state_dict(weights: Path) -> dict[str, torch.Tensor]:
    """The tensors of a state dict file, refusing a checkpoint and a pickle of anything else."""
    if not weights.is_file():
        raise PredictError(f"{weights}: no such weights file")
    try:
        if weights.suffix == ".safetensors":
            with safe_open(str(weights), framework="pt") as fh:
                if "msdpn" in (fh.metadata() or {}):
                    raise PredictError(f"{weights}: an msdpn-bench checkpoint; pass it with --checkpoint")
                state = {k: fh.get_tensor(k) for k in fh.keys()}
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # notes on the pickle protocol
                state = torch.load(weights, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        raise PredictError(f"{weights}: refused: it pickles objects other than tensors, and loading "
                           "those could run code; save a state dict of tensors") from None
    except (SafetensorError, OSError, RuntimeError, ValueError, EOFError) as exc:
        if isinstance(exc, MsdpnError):
            raise
        raise PredictError(f"{weights}: not a state dict file ({one_line(exc)})") from None
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise PredictError(f"{weights}: expected a state dict (names -> tensors)")
    return state


def _on(predictor: Predictor, device: torch.device) -> Predictor:
    """``predictor`` with its (eager) model moved to ``device``."""
    predictor.model.to(device)
    predictor.device = device
    return predictor


def with_precision(predictor: Predictor, precision: str | None,
                   log: Callable[[str], None] | None = None) -> Predictor:
    """``predictor`` (as loaded: the eager model, or an ONNX file) set to run ``precision``
    (:data:`~msdpn_bench.predict.precision.PRECISIONS`; ``None``: as loaded, an ONNX file in its own precision); for
    ``"auto"``, with a :class:`~msdpn_bench.predict.precision.Chooser` of every variant it gives.

    Raises:
        PredictError: a precision these weights or this device cannot run, in one line.
    """
    if precision is not None and precision not in PRECISIONS:
        raise PredictError(f"--precision {precision!r}: use one of {', '.join(PRECISIONS)}")
    own = predictor.precision
    onnx = isinstance(predictor.model, OnnxModel)
    if precision is None or precision == own:
        return predictor
    if precision == "auto":
        candidates = _variants(predictor)
        if len(candidates) == 1:
            if log is not None:
                log(f"precision auto: {own} ({predictor.backend}), the only variant here{_why_alone(predictor)}")
            return predictor
        predictor.chooser = Chooser(candidates, log=log)
        return predictor
    if onnx:
        raise PredictError(f"{predictor.source}: an {own} ONNX file runs as {own}; --precision {precision} "
                           f"runs {'a checkpoint (--checkpoint)' if precision != 'int8' else 'an INT8 export'}")
    if precision == "int8":
        raise PredictError("--precision int8 runs an INT8 ONNX file: write one with msdpn-bench export --format onnx "
                           "--quantize int8 --calibrate STORE, and pass it with --onnx")
    why = bf16_missing(predictor.device)
    if why is not None:
        raise PredictError(f"--precision bf16: {why}; use --precision fp32 or auto")
    return dataclasses.replace(predictor, autocast=torch.bfloat16)


def _variants(predictor: Predictor) -> dict[str, Predictor]:
    """Every variant ``predictor``'s weights give, by precision, fp32 first where there is one."""
    out: dict[str, Predictor] = {}
    eager = dataclasses.replace(predictor)  # a variant of its own: the chooser goes on ``predictor``
    if isinstance(predictor.model, OnnxModel):
        if predictor.precision == "fp32":
            return {"fp32": predictor}
        reference = _reference_checkpoint(predictor)
        if reference is None:
            return {predictor.precision: predictor}
        eager = reference
    out["fp32"] = eager
    if bf16_missing(eager.device) is None:
        out["bf16"] = dataclasses.replace(eager, autocast=torch.bfloat16)
    if isinstance(predictor.model, OnnxModel):
        out[predictor.precision] = dataclasses.replace(predictor)
    return out


def _reference_checkpoint(predictor: Predictor) -> Predictor | None:
    """The fp32 eager predictor of the checkpoint an ONNX file was exported from, rendering as
    the file does; ``None`` where that checkpoint is not there."""
    path = predictor.model.meta.get("checkpoint")  # type: ignore[union-attr]
    if not path or not Path(path).is_file():
        return None
    return predictor_from_checkpoint(path, predictor.config.size)


def _why_alone(predictor: Predictor) -> str:
    if isinstance(predictor.model, OnnxModel):
        if predictor.precision == "fp32":
            return " (an fp32 ONNX file)"
        return (f" (the checkpoint it was exported from, {predictor.model.meta.get('checkpoint')}, is not here, "
                "so there is no fp32 to check it against)")
    why = bf16_missing(predictor.device)
    return f" (no bf16: {why})" if why else ""
