"""Speed against accuracy on this machine: ``msdpn-bench profile --frontier`` (docs/predict-export.md).

For each checkpoint, at each size (its training size and half of it, or the ``--size`` given)
and each variant (:data:`VARIANTS`: eager fp32, eager bf16 where the CPU has it, its ONNX export
in fp32, and that export quantized to INT8, calibrated at the size on the store's training
frames, :mod:`msdpn_bench.quantize`):

- **latency** p50 and p95 of one frame at batch 1 (``Predictor.predict_sample``: the forward, the
  input's conversion and the clamp), the variants taking turns frame by frame so that each sees
  the same load, after one warm-up call each;
- **frames per second** through the whole ``predict`` path: ``predict --store S --split test``'s
  streaming run (read, render, model, write a folder of PNGs and previews), its summary's
  ``steady_frames_per_s``;
- **RMSE, REL, δ1** on the store's test split, rendered as ``evaluate`` renders it.

A point is on the **Pareto front** when no other point is both faster (latency p50) and more
accurate (RMSE). :func:`write` puts them in ``frontier.csv``, ``frontier.json`` and
``frontier.png`` (RMSE against latency, the front drawn, the CPU's model and flags, the threads,
the date and the load average in the title: on a machine shared with other jobs, latencies are
comparable within one run only).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import date
from pathlib import Path
from typing import Any

import numpy as np
import torch

#: Variant names, in the order they are measured.
VARIANTS = ("eager-fp32", "eager-bf16", "onnx-fp32", "onnx-int8")
#: Timed frames per variant for the latency.
DEFAULT_RUNS = 10
#: The files :func:`write` writes.
OUTPUTS = ("frontier.csv", "frontier.json", "frontier.png")
#: RMSEs this share apart are the same accuracy on the front: the same network in eager PyTorch
#: and onnxruntime differs by fp32's rounding (727.587769 against 727.587772 mm, measured).
RMSE_TIE = 1e-5


@dataclass(frozen=True)
class FrontierPoint:
    """One variant of one checkpoint at one size.

    Attributes:
        checkpoint: the checkpoint file.
        model: the model's label (``"msdpn (stages=2)"``), with its input method in ``input_method``.
        size: ``(H, W)`` rendered and predicted at.
        variant: one of :data:`VARIANTS`.
        latency_p50_ms, latency_p95_ms: one frame at batch 1, milliseconds.
        frames_per_s: through ``predict``'s streaming path (read, render, model, write).
        rmse, rel, delta1: on the test split; ``rmse`` in ``units``, ``delta1`` in percent.
        frames: test frames scored and streamed.
        pareto: on the Pareto front of every point measured together.
    """

    checkpoint: str
    model: str
    input_method: str
    size: tuple[int, int]
    variant: str
    latency_p50_ms: float
    latency_p95_ms: float
    frames_per_s: float | None
    rmse: float
    rel: float
    delta1: float
    units: str
    frames: int
    pareto: bool = False

    def as_json(self) -> dict[str, Any]:
        """Every attribute; ``size`` as ``[H, W]``."""
        return {**dataclasses.asdict(self), "size": list(self.size)}


def sizes_of(name: str, trained: tuple[int, int]) -> list[tuple[int, int]]:
    """The training size and half of it (fitted to what the model's card accepts), largest first."""
    from msdpn_bench.run_models import card

    half = card(name).input_sizes.fit((trained[0] // 2, trained[1] // 2))
    return [tuple(trained)] + ([half] if half != tuple(trained) and half[0] < trained[0] else [])  # type: ignore[list-item]


def measure(checkpoints: Sequence[str | Path], store: str | Path, *, sizes: Sequence[tuple[int, int]] = (),
            frames: int | None = None, runs: int = DEFAULT_RUNS, calibrate_frames: int | None = None,
            echo: Callable[[str], None] = print) -> list[FrontierPoint]:
    """Every point of the frontier (module docstring), the Pareto front marked.

    Args:
        checkpoints: ``msdpn-bench train`` checkpoints.
        store: a store path or dataset name: its training frames calibrate INT8, its test split
            is scored and streamed.
        sizes: ``(H, W)`` to measure at (default: each checkpoint's :func:`sizes_of`).
        frames: score and stream at most this many test frames (default: all).
        runs: timed frames per variant for the latency.
        calibrate_frames: INT8's calibration frames (default :data:`msdpn_bench.quantize.DEFAULT_FRAMES`).
        echo: progress lines.
    """
    from msdpn_data.catalog import open_dataset

    from msdpn_bench.checkpoint import restore

    handle = open_dataset(store)
    points: list[FrontierPoint] = []
    try:
        for ckpt in checkpoints:
            restored = restore(ckpt)
            for size in sizes or sizes_of(restored.name, restored.config.size):
                points += _at_size(Path(ckpt), restored, handle, tuple(size), frames, runs, calibrate_frames, echo)
    finally:
        handle.close()
    return mark_pareto(points)


def _at_size(ckpt: Path, restored: Any, handle: Any, size: tuple[int, int], frames: int | None, runs: int,
             calibrate_frames: int | None, echo: Callable[[str], None]) -> list[FrontierPoint]:
    from msdpn_bench import quantize as q
    from msdpn_bench.export import export
    from msdpn_bench.predict.loading import load_predictor, with_precision
    from msdpn_bench.predict.precision import bf16_missing
    from msdpn_bench.run_models import describe

    cfg = restored.config
    label = describe(restored.name, cfg.builder_args)
    echo(f"frontier: {label} {cfg.input_method} at {size[0]}x{size[1]} ({ckpt})")
    with tempfile.TemporaryDirectory(prefix="msdpn-frontier-") as tmp:
        fp32 = export(ckpt, "onnx", Path(tmp) / "fp32.onnx")
        at_size = cfg.replace(data=dataclasses.replace(cfg.data, size=size))
        feeds = q.calibration_feeds(at_size, handle, fp32.inputs, calibrate_frames or q.DEFAULT_FRAMES)
        done = q.quantize(fp32.path.read_bytes(), feeds, {"store": str(handle.path), "split": "train",
                                                          "frames": len(feeds)})
        (Path(tmp) / "int8.onnx").write_bytes(done.data)
        eager = load_predictor(checkpoint=ckpt, size=size)
        variants = {"eager-fp32": eager}
        if bf16_missing(eager.device) is None:
            variants["eager-bf16"] = with_precision(load_predictor(checkpoint=ckpt, size=size), "bf16")
        variants["onnx-fp32"] = load_predictor(onnx=fp32.path, size=size)
        variants["onnx-int8"] = load_predictor(onnx=Path(tmp) / "int8.onnx", size=size)
        view = _test_view(at_size, handle, frames)
        latency = _latencies(variants, view[0], runs)
        out = []
        for name, predictor in variants.items():
            scores = _scores(predictor, view, handle.depth_units)
            fps = _stream_rate(predictor, handle, len(view), Path(tmp) / f"stream-{name}")
            p50, p95 = np.percentile(np.asarray(latency[name]) * 1e3, [50, 95])
            out.append(FrontierPoint(str(ckpt), label, cfg.input_method, size, name, round(float(p50), 3),
                                     round(float(p95), 3), fps, round(scores.rmse, 6), round(scores.rel, 6),
                                     round(scores.delta1, 4), scores.units, len(view)))
            echo(f"  {name}: p50 {p50:.1f} ms, p95 {p95:.1f} ms, {fps or 0:.2f} frames/s through predict, "
                 f"RMSE {scores.rmse:.4g} {scores.units}")
    return out


def _test_view(cfg: Any, handle: Any, frames: int | None) -> Any:
    """The test split as ``evaluate`` renders it, its first ``frames`` frames."""
    from msdpn_bench.run_views import view

    test = view(cfg, handle, "test", train=False)
    if len(test) == 0:
        raise ValueError(f"{handle.path}: no test frames to score the frontier on")
    return test if frames is None else torch.utils.data.Subset(test, range(min(frames, len(test))))


def _latencies(variants: dict[str, Any], sample: dict[str, Any], runs: int) -> dict[str, list[float]]:
    """Seconds of ``runs`` frames of each variant on ``sample``, the variants taking turns."""
    for predictor in variants.values():
        predictor.predict_sample(sample)  # warm-up: kernels, memory, packed weights
    times: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(runs):
        for name, predictor in variants.items():
            start = time.perf_counter()
            predictor.predict_sample(sample)
            times[name].append(time.perf_counter() - start)
    return times


def _scores(predictor: Any, view: Any, units: str) -> Any:
    """RMSE, REL, δ1 of ``predictor`` over ``view``, pooled over pixels as ``evaluate`` pools them."""
    from msdpn_bench.metrics import MetricAccumulator

    acc = MetricAccumulator(units)
    for i in range(len(view)):
        sample = view[i]
        depth = torch.from_numpy(predictor.predict_sample(sample))[None, None]
        acc.update(depth, sample["gt"][None], sample["mask"][None])
    return acc.result()


def _stream_rate(predictor: Any, handle: Any, frames: int, out: Path) -> float | None:
    """``steady_frames_per_s`` of ``predict --store --split test`` (``frames`` frames) into a folder."""
    from msdpn_bench.predict import run as predict_run
    from msdpn_bench.predict.sources import StoreFrames
    from msdpn_bench.predict.writers import open_writer

    source = StoreFrames(handle, split="test")
    source.indices = source.indices[:frames]  # the frames scored
    source.total = int(source.indices.size)
    summary = predict_run.run(predictor, source, open_writer(out, scale=predictor.depth_range), echo=lambda _: None)
    return summary["steady_frames_per_s"]


def mark_pareto(points: list[FrontierPoint]) -> list[FrontierPoint]:
    """``points`` with ``pareto`` set where no other point is at least as fast and as accurate
    and better in one of the two (latency p50, RMSE); RMSEs within :data:`RMSE_TIE` of each
    other count as the same accuracy."""
    def dominated(p: FrontierPoint) -> bool:
        return any(q.latency_p50_ms <= p.latency_p50_ms and q.rmse <= p.rmse * (1 + RMSE_TIE)
                   and (q.latency_p50_ms < p.latency_p50_ms or q.rmse < p.rmse * (1 - RMSE_TIE)) for q in points)

    return [dataclasses.replace(p, pareto=not dominated(p)) for p in points]


def fastest_within(points: Sequence[FrontierPoint], margin: float) -> FrontierPoint:
    """The fastest point whose RMSE is at most ``margin`` (in the RMSE's units) above the best's:
    how a robot chooses (docs/predict-export.md)."""
    best = min(p.rmse for p in points)
    return min((p for p in points if p.rmse <= best + margin), key=lambda p: p.latency_p50_ms)


def write(points: Sequence[FrontierPoint], out: str | Path) -> list[Path]:
    """``frontier.csv``, ``frontier.json`` and ``frontier.png`` in the folder ``out``; the JSON
    holds ``machine`` (the plot's title), ``cpu``, ``threads``, ``date``, ``load_average`` and
    ``points`` (:meth:`FrontierPoint.as_json` each)."""
    from msdpn_core.atomic import atomic_write

    from msdpn_bench.speed import cpu_summary

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = [p.as_json() for p in points]
    machine = {"cpu": cpu_summary(), "threads": torch.get_num_threads(), "date": date.today().isoformat(),
               "load_average": round(os.getloadavg()[0], 2)}
    title = "{cpu}, {threads} threads, {date}, load average {load_average:.1f}".format(**machine)
    paths = [out / name for name in OUTPUTS]
    with atomic_write(paths[0]) as tmp, tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["checkpoint"])
        writer.writeheader()
        writer.writerows([{**r, "size": f"{r['size'][0]}x{r['size'][1]}"} for r in rows])
    with atomic_write(paths[1]) as tmp:
        tmp.write_text(json.dumps({"machine": title, **machine, "points": rows}, indent=2) + "\n")
    with atomic_write(paths[2]) as tmp:
        plot(points, tmp, title)
    return paths


#: A marker per variant in the plot.
_MARKERS = {"eager-fp32": "o", "eager-bf16": "D", "onnx-fp32": "s", "onnx-int8": "^"}


def plot(points: Sequence[FrontierPoint], path: str | Path, title: str) -> None:
    """RMSE against latency p50, one marker per variant, a colour per checkpoint and size, the
    Pareto front as a line."""
    from msdpn_bench.report.plots import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5.5))
    groups = sorted({(p.model, p.input_method, p.size) for p in points}, key=str)
    colours = {g: plt.cm.tab10(i % 10) for i, g in enumerate(groups)}
    for p in points:
        g = (p.model, p.input_method, p.size)
        ax.scatter(p.latency_p50_ms, p.rmse, marker=_MARKERS.get(p.variant, "x"), color=colours[g], s=45,
                   edgecolors="black" if p.pareto else "none", zorder=3)
    front = sorted((p for p in points if p.pareto), key=lambda p: p.latency_p50_ms)
    if front:
        ax.step([p.latency_p50_ms for p in front], [p.rmse for p in front], where="post", color="black", lw=1,
                alpha=0.6, label="Pareto front", zorder=2)
    for g, colour in colours.items():
        ax.scatter([], [], color=colour, marker="o", label=f"{g[0]} {g[1]} {g[2][0]}x{g[2][1]}")
    for name, marker in _MARKERS.items():
        if any(p.variant == name for p in points):
            ax.scatter([], [], color="grey", marker=marker, label=name)
    units = points[0].units if points else "m"
    ax.set_xscale("log")
    ax.set_xlabel("latency p50, batch 1 [ms, log scale] (lower is faster)")
    ax.set_ylabel(f"RMSE on the test split [{units}] (lower is better)")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, format="png")
    plt.close(fig)


def frontier_table(points: Sequence[FrontierPoint]) -> str:
    """A Markdown table of the points, the front's marked with ``*``."""
    lines = ["| model | input | size | variant | p50 ms | p95 ms | frames/s (predict) | RMSE | REL | δ1 % | front |",
             "|---|---|---|---|---:|---:|---:|---:|---:|---:|:-:|"]
    for p in points:
        fps = f"{p.frames_per_s:.2f}" if p.frames_per_s is not None else "-"
        lines.append(f"| {p.model} | {p.input_method} | {p.size[0]}x{p.size[1]} | {p.variant} | {p.latency_p50_ms:.1f} "
                     f"| {p.latency_p95_ms:.1f} | {fps} | {p.rmse:.4g} {p.units} | {p.rel:.4f} | {p.delta1:.2f} "
                     f"| {'*' if p.pareto else ''} |")
    return "\n".join(lines) + "\n"
