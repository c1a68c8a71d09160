"""The scan dropout study (the paper's Fig. 4): RMSE and delta_1 against the scan keep ratio.

One model is trained per input method (or reused from the cache, as ``compare`` does), on the
run configuration's scans, then evaluated once per keep ratio with a
:class:`~msdpn_data.views.DropoutConfig` whose random beam dropout is seeded by (run seed, frame
index): every frame loses the same beams for proj-d and ref-d, and, because a smaller ratio keeps
a prefix of the same permutation, the beams kept at 0.25 are a subset of those kept at 0.5.
Decimation mode first keeps every k-th beam (``decimate_deg``, e.g. 1.0 to emulate an LDS-01
from a 0.25 deg UST-20LX), then drops at random. Writes ``dropout.csv``, ``dropout.json``,
``dropout_rmse.png`` and ``dropout_delta1.png`` into the output folder.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from msdpn_core.dropout import decimate_scan
from msdpn_core.errors import GeometryError, MsdpnError
from msdpn_data.store import open_store
from msdpn_data.views import DropoutConfig

from msdpn_bench import data as bench_data
from msdpn_bench.ablation import train_or_reuse
from msdpn_bench.checkpoint import load_checkpoint
from msdpn_bench.compare import plan_runs
from msdpn_bench.config import RunConfig
from msdpn_bench.distributed import pick_device
from msdpn_bench.evaluate import evaluate_model, model_from_checkpoint, run_config
from msdpn_bench.train import LAST

#: The files :func:`sweep_dropout` writes.
OUTPUTS = ("dropout.csv", "dropout.json", "dropout_rmse.png", "dropout_delta1.png")
DEFAULT_KEEP_RATIOS = (1.0, 0.75, 0.5, 0.25, 0.1)


class SweepError(MsdpnError, ValueError):
    """Bad sweep options: keep ratios, input methods, decimation."""


@dataclass(frozen=True)
class SweepPoint:
    """One model at one keep ratio.

    Attributes:
        input_method: ``"proj-d"`` or ``"ref-d"``.
        keep_ratio: share of the (decimated) scan's valid beams kept, in ``[0, 1]``.
        decimate_deg: degrees between beams after decimation, or ``None``.
        rmse: in ``rmse_units``; rel: unitless; delta1..3: percent.
        pixels, images: what the metrics were computed over.
        checkpoint: the run evaluated.
    """

    input_method: str
    keep_ratio: float
    decimate_deg: float | None
    rmse: float
    rmse_units: str
    rel: float
    delta1: float
    delta2: float
    delta3: float
    pixels: int
    images: int
    checkpoint: str


def parse_keep_ratios(text: str) -> list[float]:
    """``"1.0,0.5,0.25"`` -> ``[1.0, 0.5, 0.25]``; each in ``[0, 1]``, no repeats."""
    ratios = []
    for item in (t.strip() for t in text.split(",")):
        try:
            value = float(item)
        except ValueError:
            raise SweepError(f"--keep-ratios: {item!r} is not a number (expected e.g. 1.0,0.5,0.25)") from None
        if not 0.0 <= value <= 1.0 or math.isnan(value):
            raise SweepError(f"--keep-ratios: {value} is outside [0, 1]")
        if value in ratios:
            raise SweepError(f"--keep-ratios: {value} is given twice")
        ratios.append(value)
    return ratios


def sweep_dropout(base: RunConfig, dataset: str | Path, out: str | Path, *,
                  keep_ratios: Sequence[float] = DEFAULT_KEEP_RATIOS,
                  input_methods: Sequence[str] = ("proj-d", "ref-d"), model: str | None = None,
                  decimate_deg: float | None = None, cache: str | Path | None = None,
                  data_root: str | Path | None = None, device: str = "auto", progress: bool = True,
                  echo: Callable[[str], None] = print) -> list[SweepPoint]:
    """Train (or reuse) one run per input method, evaluate each at every keep ratio, write
    the CSV, JSON and the two plots.

    Args:
        base: the configuration; ``model`` overrides its ``model``.
        dataset: a store path or dataset name.
        out: the output folder; runs go to ``cache`` (default ``<out>/runs``).
        keep_ratios: shares of beams kept, each in ``[0, 1]``.
        decimate_deg: keep every k-th beam first, k chosen so beams are this many degrees apart.
    """
    from msdpn_bench.plots import plot_sweep

    if not keep_ratios:
        raise SweepError("--keep-ratios: give at least one keep ratio")
    for method in input_methods:
        if method not in ("rgb", "proj-d", "ref-d"):
            raise SweepError(f"--input-methods: {method!r} is not rgb, proj-d or ref-d")
    if decimate_deg is not None and not (math.isfinite(decimate_deg) and decimate_deg > 0):
        raise SweepError(f"--decimate-deg: expected a positive angle in degrees, got {decimate_deg}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(cache) if cache is not None else out / "runs"
    store_path = bench_data.resolve(dataset, data_root)
    identity = bench_data.identity(store_path)
    units = bench_data.store_facts(store_path)["depth_units"]
    if decimate_deg is not None:
        _check_decimation(store_path, math.radians(decimate_deg))
    name = model or base["model"]
    plans = plan_runs(base, identity, cache, [name], list(input_methods))
    dev = pick_device(device)
    points: list[SweepPoint] = []
    for i, plan in enumerate(plans, 1):
        what = f"[{i}/{len(plans)}] {plan.model} {plan.input_method}"
        train_or_reuse(plan, store_path, data_root=data_root, progress=progress, echo=echo, what=what)
        path = plan.folder / LAST
        ckpt = load_checkpoint(path)
        cfg = run_config(ckpt)
        net = model_from_checkpoint(ckpt, path)
        for ratio in keep_ratios:
            dropout = DropoutConfig(mode="random" if decimate_deg is None else "decimate", keep_ratio=ratio,
                                    target_increment=None if decimate_deg is None else math.radians(decimate_deg),
                                    seed=int(cfg["seed"]), bridge=bool(base["data"]["dropout_bridge"]))
            view = bench_data.view(cfg, store_path, cfg["data"]["eval_split"], train=False, dropout=dropout)
            acc = evaluate_model(net, view, plan.input_method, units=units,
                                 batch_size=int(cfg["eval"]["batch_size"]), device=dev)
            m = acc.result(cfg["eval"]["mode"])
            points.append(SweepPoint(plan.input_method, ratio, decimate_deg, m.rmse, m.units, m.rel,
                                     m.delta1, m.delta2, m.delta3, m.pixels, m.images, str(path)))
            echo(f"{what} keep {ratio:g}: RMSE {m.rmse:.4g} {m.units}, d1 {m.delta1:.2f}%")
    (out / "dropout.csv").write_text(to_csv(points))
    (out / "dropout.json").write_text(json.dumps(
        {"dataset": identity, "model": name, "split": base["data"]["eval_split"], "rmse_units": units,
         "delta_units": "%", "decimate_deg": decimate_deg, "points": [asdict(p) for p in points]},
        indent=2) + "\n")
    title = f"{identity['dataset']}, {name}" + (f", scans decimated to {decimate_deg:g} deg" if decimate_deg else "")
    plot_sweep(points, out / "dropout_rmse.png", out / "dropout_delta1.png", title=title)
    return points


def _check_decimation(store_path: Path, increment: float) -> None:
    """Refuse, before any training, a decimation finer than some sequence's laser."""
    store = open_store(store_path)
    try:
        for sequence in store.sequences:
            first = store.indices(sequence=sequence)
            if first.size:
                try:
                    decimate_scan(store.read(int(first[0]), ("scan",))["scan"], increment)
                except GeometryError as exc:
                    raise SweepError(f"{store_path} (sequence {sequence}): --decimate-deg: {exc}") from None
    finally:
        store.close()


def to_csv(points: Sequence[SweepPoint]) -> str:
    """One line per (input method, keep ratio); raw numbers, units in their own column."""
    buf = io.StringIO()
    names = list(SweepPoint.__dataclass_fields__)
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(names)
    for p in points:
        writer.writerow(["" if v is None else (repr(v) if isinstance(v, float) else v)
                         for v in (getattr(p, n) for n in names)])
    return buf.getvalue()
