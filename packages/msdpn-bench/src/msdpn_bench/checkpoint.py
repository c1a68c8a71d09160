"""Checkpoints: safetensors for every tensor, JSON for everything else; loading runs no code.

One ``.safetensors`` file holds the model's state dict (``model/<name>``), the optimizer's
tensors (``optim/<param index>/<name>``), the RNG states as uint8 tensors (``rng/...``) and, in
the safetensors header's metadata under ``"msdpn"``, a JSON document: format version, model
name and builder arguments, input method, the run's configuration, epoch and step, the
optimizer's param groups and non-tensor state, the grad scaler's state, the
Python and NumPy RNG states, and whether the run is complete. Files are written to a temporary
name in the same folder, flushed to disk and moved into place with ``os.replace``
(:func:`msdpn_core.atomic.atomic_write`), so a killed run, or one whose disk filled up, leaves
either the previous checkpoint or the new one, never a torn file nor a temporary one.

:func:`run_meta` is the one writer of a run's metadata (``msdpn-bench train`` and
:func:`msdpn_bench.testing.untrained_checkpoint` both call it) and :func:`restore` the one reader
that turns a checkpoint back into a model: evaluation, export, predict and the comparisons'
pictures all restore through it.
"""

from __future__ import annotations

import json
import random
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from msdpn_core.atomic import atomic_write
from msdpn_core.errors import DiskFullError, MsdpnError, one_line
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file
from torch import nn

from msdpn_bench.config import RunConfig
from msdpn_bench.run_models import create_to_fill

FORMAT = "msdpn-checkpoint"
VERSION = 1


class CheckpointError(MsdpnError):
    """A checkpoint is unreadable, not ours, or made for another model or input method."""


@dataclass
class Checkpoint:
    """What a checkpoint file holds.

    Attributes:
        meta: the JSON document (``model``, ``model_args``, ``input_method``, ``config``,
            ``epoch``, ``step``, ``complete`` and the training state).
        model_state: the model's state dict (CPU tensors).
        optim_tensors: ``{param index: {name: tensor}}``, the optimizer's per-parameter tensors.
        rng_tensors: ``{"torch": ..., "loader": ..., "cuda/0": ...}`` uint8 RNG states.
    """

    meta: dict[str, Any]
    model_state: dict[str, torch.Tensor]
    optim_tensors: dict[int, dict[str, torch.Tensor]] = field(default_factory=dict)
    rng_tensors: dict[str, torch.Tensor] = field(default_factory=dict)

    @property
    def model(self) -> str:
        """The registry name of the model."""
        return str(self.meta["model"])

    @property
    def input_method(self) -> str:
        """``"rgb"``, ``"proj-d"`` or ``"ref-d"``."""
        return str(self.meta["input_method"])

    def optimizer_state(self) -> dict[str, Any]:
        """The optimizer state dict, ready for ``optimizer.load_state_dict``."""
        state: dict[int, dict[str, Any]] = {}
        for index, values in self.meta.get("optim_scalars", {}).items():
            state.setdefault(int(index), {}).update(values)
        for index, tensors in self.optim_tensors.items():
            state.setdefault(index, {}).update(tensors)
        return {"state": state, "param_groups": self.meta["optim_groups"]}

    def check_matches(self, path: str | Path, model: str, input_method: str) -> None:
        """Refuse to use this checkpoint for another model or input method."""
        if self.model != model or self.input_method != input_method:
            raise CheckpointError(
                f"{path}: made for model {self.model!r} with input method {self.input_method!r}; "
                f"this run uses model {model!r} with input method {input_method!r}"
            )


def _cpu(t: torch.Tensor) -> torch.Tensor:
    # clone: safetensors refuses tensors that share memory (tied weights, views)
    return t.detach().to("cpu").contiguous().clone()


def rng_state(loader_generator: torch.Generator | None = None) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Capture torch (CPU and CUDA), DataLoader, NumPy and Python RNG states."""
    tensors = {"torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        for i, s in enumerate(torch.cuda.get_rng_state_all()):
            tensors[f"cuda/{i}"] = s
    if loader_generator is not None:
        tensors["loader"] = loader_generator.get_state()
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    tensors["numpy"] = torch.from_numpy(np.asarray(keys, dtype=np.uint32).view(np.uint8).copy())
    version, pystate, pygauss = random.getstate()
    extra = {"numpy": [kind, int(pos), int(has_gauss), float(gauss)],
             "python": [version, list(pystate), pygauss]}
    return tensors, extra


def restore_rng(ckpt: Checkpoint, loader_generator: torch.Generator | None = None) -> None:
    """Put back the RNG states captured by :func:`rng_state`."""
    t, extra = ckpt.rng_tensors, ckpt.meta.get("rng", {})
    if "torch" in t:
        torch.set_rng_state(t["torch"])
    if torch.cuda.is_available():
        for key, s in t.items():
            if key.startswith("cuda/") and int(key[5:]) < torch.cuda.device_count():
                torch.cuda.set_rng_state(s, int(key[5:]))
    if loader_generator is not None and "loader" in t:
        loader_generator.set_state(t["loader"])
    if "numpy" in t and "numpy" in extra:
        kind, pos, has_gauss, gauss = extra["numpy"]
        keys = t["numpy"].numpy().view(np.uint32)
        np.random.set_state((kind, keys, pos, has_gauss, gauss))
    if "python" in extra:
        version, pystate, pygauss = extra["python"]
        random.setstate((version, tuple(pystate), pygauss))


def save_checkpoint(path: str | Path, *, model_state: dict[str, torch.Tensor], meta: dict[str, Any],
                    optimizer_state: dict[str, Any] | None = None,
                    rng_tensors: dict[str, torch.Tensor] | None = None) -> Path:
    """Write a checkpoint atomically.

    Args:
        path: the ``.safetensors`` file to create or replace.
        model_state: the model's state dict (any device; stored on CPU).
        meta: JSON-serialisable metadata; must hold ``model`` and ``input_method``.
        optimizer_state: an ``optimizer.state_dict()``; its tensors go to safetensors.
        rng_tensors: uint8 RNG states from :func:`rng_state`.

    Raises:
        DiskFullError: the disk filled up; ``path`` is as it was, and the message says what it
            holds.
    """
    path = Path(path)
    tensors = {f"model/{k}": _cpu(v) for k, v in model_state.items()}
    meta = dict(meta, format=FORMAT, version=VERSION)
    if optimizer_state is not None:
        scalars: dict[str, dict[str, Any]] = {}
        for index, values in optimizer_state["state"].items():
            for name, value in values.items():
                if isinstance(value, torch.Tensor):
                    tensors[f"optim/{index}/{name}"] = _cpu(value)
                else:
                    scalars.setdefault(str(index), {})[name] = value
        meta["optim_scalars"] = scalars
        meta["optim_groups"] = optimizer_state["param_groups"]
    for key, value in (rng_tensors or {}).items():
        tensors[f"rng/{key}"] = _cpu(value)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_write(path) as tmp:
            save_file(tensors, str(tmp), metadata={"msdpn": json.dumps(meta)})
    except DiskFullError as exc:
        raise exc.adding(held=_kept(path)) from exc
    return path


def _kept(path: Path) -> str:
    """What a checkpoint file that could not be replaced still holds, for a message."""
    try:
        epoch = checkpoint_meta(path).get("epoch")
    except CheckpointError:
        return f"{path.name} was not written"
    return f"{path.name} still holds the checkpoint of epoch {epoch}, intact"


#: Keys named in a message about weights that do not fit, per kind (missing, unexpected, shape).
KEYS_SHOWN = 3


def load_model_state(model: torch.nn.Module, ckpt: Checkpoint, path: str | Path,
                     built: dict[str, Any] | None = None) -> None:
    """Load the checkpoint's weights into ``model`` (strict), or say in one line why they do not
    fit: how many keys are missing, unexpected or of another shape, the first of each, and what
    the checkpoint says it is against what was built.

    Args:
        model: the network to fill.
        ckpt: the checkpoint, or a plain state dict wrapped as ``Checkpoint({"model": name}, state)``.
        path: the file, for the message.
        built: what ``model`` was built as: ``model``, ``model_args`` and ``input_method``, as
            a checkpoint's metadata names them; default: the checkpoint's own (``model`` was
            rebuilt from it).

    Raises:
        CheckpointError: the weights do not fit; the error torch raised, if any, is its cause.
    """
    try:
        model.load_state_dict(ckpt.model_state, strict=True)
    except RuntimeError as exc:  # its message lists every key: kept as the cause, for --debug
        detail = ", ".join(state_mismatch(model.state_dict(), ckpt.model_state)) or one_line(exc)
        said = describe_meta(ckpt.meta) if ckpt.meta.get("format") == FORMAT else \
            "a plain state dict, with no metadata saying what it was made for"
        mine = describe_meta(built if built is not None else ckpt.meta)
        raise CheckpointError(f"{path}: weights do not fit: {detail}; the file says {said}; "
                              f"built here: {mine}") from exc


def state_mismatch(expected: dict[str, torch.Tensor], given: dict[str, torch.Tensor]) -> list[str]:
    """What keeps ``given`` from loading into a model whose state dict is ``expected``: one
    phrase per kind, ``"2 missing (a, b)"``, ``"1 unexpected (c)"``, ``"1 of another shape
    (d: 64x4x3x3 given, 64x3x3x3 expected)"``, each naming the first :data:`KEYS_SHOWN` keys in
    the model's (or the file's) order; empty when they fit."""
    missing = [k for k in expected if k not in given]
    unexpected = [k for k in given if k not in expected]
    shapes = [f"{k}: {_shape(given[k])} given, {_shape(v)} expected"
              for k, v in expected.items() if k in given and given[k].shape != v.shape]
    return [f"{len(keys)} {what} ({', '.join(keys[:KEYS_SHOWN])}{', ...' if len(keys) > KEYS_SHOWN else ''})"
            for what, keys in (("missing", missing), ("unexpected", unexpected), ("of another shape", shapes))
            if keys]


def describe_meta(meta: dict[str, Any]) -> str:
    """``"model 'msdpn' (stages=2), input method 'ref-d'"``: what a checkpoint's metadata (or a
    description of a built model with the same keys) says a model is."""
    args = meta.get("model_args") or {}
    text = f"model {meta.get('model')!r}"
    text += " (" + ", ".join(f"{k}={v!r}" for k, v in sorted(args.items())) + ")" if args else " (its defaults)"
    method = meta.get("input_method")
    return text + (f", input method {method!r}" if method else "")


def _shape(t: torch.Tensor) -> str:
    return "x".join(map(str, t.shape)) or "scalar"


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Read a checkpoint written by :func:`save_checkpoint` (no pickle, no code execution)."""
    meta, tensors = _read(Path(path), with_tensors=True)
    ckpt = Checkpoint(meta, {})
    for key, value in tensors.items():
        section, _, rest = key.partition("/")
        if section == "model":
            ckpt.model_state[rest] = value
        elif section == "optim":
            index, _, name = rest.partition("/")
            ckpt.optim_tensors.setdefault(int(index), {})[name] = value
        elif section == "rng":
            ckpt.rng_tensors[rest] = value
    return ckpt


def checkpoint_meta(path: str | Path) -> dict[str, Any]:
    """The metadata of a checkpoint written by :func:`save_checkpoint`, from its header alone
    (no tensor is read): whether a run is ``complete``, its model, its configuration."""
    return _read(Path(path), with_tensors=False)[0]


def _read(path: Path, with_tensors: bool) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        with safe_open(str(path), framework="pt") as fh:
            header = fh.metadata() or {}
            tensors = {k: fh.get_tensor(k) for k in fh.keys()} if with_tensors else {}
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(f"{path}: not a safetensors checkpoint ({exc})") from None
    try:
        meta = json.loads(header["msdpn"])
    except (KeyError, json.JSONDecodeError):
        raise CheckpointError(f"{path}: a safetensors file, but not an msdpn checkpoint "
                              "(no 'msdpn' metadata)") from None
    if meta.get("format") != FORMAT or int(meta.get("version", 0)) > VERSION:
        raise CheckpointError(f"{path}: unsupported checkpoint format {meta.get('format')!r} "
                              f"version {meta.get('version')!r}")
    return meta, tensors


# ---- a run's metadata, and a model restored from it ---------------------------------------

def model_meta(cfg: RunConfig) -> dict[str, Any]:
    """What a run's model is built as, in a checkpoint's metadata keys: ``model``,
    ``model_args`` and ``input_method`` (what :func:`load_model_state`'s messages compare)."""
    return {"model": cfg.model, "model_args": cfg.builder_args, "input_method": cfg.input_method}


def run_meta(cfg: RunConfig, dataset: dict[str, Any] | None, depth_range: tuple[float, float] | None, *,
             epoch: int = 0, step: int = 0, seconds: float = 0.0, complete: bool = False,
             world_size: int = 1) -> dict[str, Any]:
    """The metadata of a checkpoint of a run of ``cfg`` (its loss resolved) after ``step``
    optimiser steps: the model, its configuration, what it was trained on and how far.

    Args:
        cfg: the run's configuration.
        dataset: the training store's identity (:attr:`msdpn_data.handle.DatasetHandle.identity`);
            ``None`` for weights trained on no store.
        depth_range: metres, the training data's valid range, which inference clamps
            predictions to (:func:`restore`).
        epoch: epochs completed.
        step: optimiser steps taken.
        seconds: training wall time so far.
        complete: whether the run reached its last step.
        world_size: processes the run trained on.
    """
    return {
        **model_meta(cfg), "loss": cfg.loss_kind, "preset": cfg.preset,
        "config": cfg.to_dict(), "dataset": dataset,
        "epoch": epoch, "step": step, "samples": step * cfg.optim.batch_size,
        "train_seconds": round(seconds, 3), "complete": complete,
        "world_size": world_size, "torch": torch.__version__,
        "depth_range": list(depth_range) if depth_range is not None else None,
    }


@dataclass(frozen=True)
class Restored:
    """A trained model as its checkpoint describes it (:func:`restore`).

    Attributes:
        model: the network rebuilt from the checkpoint's model name, input method and builder
            arguments, its weights loaded, in eval mode, on the CPU.
        config: the run's configuration: the view the model was trained on (size, crop, seed).
        input_method: ``"rgb"``, ``"proj-d"`` or ``"ref-d"``, what the model takes.
        depth_range: metres, the training dataset's valid range, which inference clamps
            predictions to (:func:`~msdpn_bench.run_models.clamp_depth`); ``None`` for a checkpoint
            that records none: clamped at 0 only.
        meta: the checkpoint's metadata (``model_args``, ``epoch``, ``step``...).
        path: the checkpoint file.
    """

    model: nn.Module
    config: RunConfig
    input_method: str
    depth_range: tuple[float, float] | None
    meta: dict[str, Any]
    path: Path

    @property
    def name(self) -> str:
        """The model's registry name."""
        return str(self.meta["model"])


def restore(path: str | Path) -> Restored:
    """The model of a checkpoint written by ``msdpn-bench train`` (or :func:`run_meta`'s
    other callers), with its configuration, input method and depth range: the one place a
    checkpoint becomes a model.

    Raises:
        CheckpointError: the file is not a checkpoint, records no run configuration, or its
            weights do not fit the model it names.
    """
    ckpt = load_checkpoint(path)
    if "config" not in ckpt.meta:
        raise CheckpointError(f"{path}: records no run configuration (not written by msdpn-bench train)")
    config = RunConfig.from_json(json.dumps(ckpt.meta["config"]), ckpt.meta.get("preset", "paper"))
    model = create_to_fill(ckpt.model, ckpt.input_method, ckpt.meta.get("model_args", {}))
    load_model_state(model, ckpt, path)
    saved = ckpt.meta.get("depth_range")
    depth_range = (float(saved[0]), float(saved[1])) if saved else None
    return Restored(model.eval(), config, ckpt.input_method, depth_range, ckpt.meta, Path(path))
