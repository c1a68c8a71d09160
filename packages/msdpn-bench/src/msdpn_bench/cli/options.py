"""Options and value parsers that several ``msdpn-bench`` commands share."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
from msdpn_core.camera import PinholeCamera, aspect_size, keeps_aspect, size_text
from msdpn_core.errors import MsdpnError
from msdpn_core.inputs import INPUT_METHODS
from msdpn_data.cli.options import height_by_width

from msdpn_bench.config import RunConfig, build_config, parse_override
from msdpn_bench.protocols import protocol_for

if TYPE_CHECKING:
    from msdpn_data.handle import DatasetHandle

Decorator = Callable[[Callable[..., Any]], Callable[..., Any]]

def _progress(_ctx: click.Context, _param: click.Parameter, value: bool | None) -> bool:
    # unset: bars only on a terminal; in a log file the stages' one-line messages remain
    return sys.stderr.isatty() if value is None else value


#: ``--progress/--no-progress``: progress bars, by default only when stderr is a terminal.
progress_option = click.option("--progress/--no-progress", default=None, callback=_progress,
                               help="Progress bars (default: only on a terminal; one line per stage either way).")

#: ``--input-method``'s choices.
INPUT_METHOD = click.Choice(INPUT_METHODS)

#: ``--output-size`` of ``predict`` and ``msdpn-ros``: :data:`msdpn_bench.predict.frames.OUTPUT_SIZES`
#: (named here, so that a command line loads no torch before it runs).
output_size_option = click.option(
    "--output-size", type=click.Choice(["camera", "model"]), default=None,
    help="The depth at the input camera's size, aligned to its colour image, with that camera's CameraInfo "
         "(camera, the default), or at the model's size as the model made it (model: no resampling).")


def check_aspect(source: PinholeCamera, sample: PinholeCamera, option: str = "--size") -> None:
    """Refuse a sample camera that stretches ``source``'s image (after any crop) when resized to
    the size ``option`` gave: fx and fy scaled apart (:func:`msdpn_core.camera.keeps_aspect`)."""
    sx, sy = sample.fx / source.fx, sample.fy / source.fy
    check_aspect_of_size((sample.height / sy, sample.width / sx), sample.size, option)


def check_aspect_of_size(source: tuple[float, float], size: tuple[int, int], option: str = "--size") -> None:
    """Refuse resizing an image of ``source`` ``(H, W)`` pixels to ``size`` ``(H, W)`` when that
    stretches it (the frames of a recording, known before any is rendered)."""
    if not keeps_aspect(source, size):
        shown = (round(source[0]), round(source[1]))
        sx, sy = size[1] / source[1], size[0] / source[0]
        raise MsdpnError(f"{option} {size_text(size)} (HxW) stretches the frame's {size_text(shown)} image "
                         f"(after any crop): x scaled by {sx:.3g}, y by {sy:.3g}; give a size of its aspect, such "
                         f"as {size_text(aspect_size(shown, size[1]))}, or --stretch")


#: ``--size``'s callback: ``"228x304"`` -> ``(228, 304)``, an image size as ``HxW`` (height
#: first, as ``data.size`` has it), the one parser of both command-line tools.
size = height_by_width


def names(_ctx: click.Context, _param: click.Parameter, value: tuple[str, ...]) -> list[str] | None:
    """``--models a,b --models c`` -> ``["a", "b", "c"]``; nothing given -> ``None``."""
    found = [n.strip() for v in value for n in v.split(",") if n.strip()]
    return found or None


def model_args(items: tuple[str, ...]) -> dict[str, Any]:
    """``--arg stages=4 --arg csfa=none`` -> ``{"stages": 4, "csfa": "none"}``."""
    args: dict[str, Any] = {}
    for item in items:
        path, value = parse_override(item)
        args[".".join(path)] = value
    return args


def data_root_option(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--data-root DIR`` (env ``MSDPN_DATA_ROOT``): where named datasets live."""
    return click.option("--data-root", type=click.Path(file_okay=False, path_type=Path),
                        envvar="MSDPN_DATA_ROOT", show_envvar=True, default=None,
                        help="Folder of the named datasets' stores.")(f)


def dataset_option(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--dataset NAME|PATH``, required."""
    return click.option("--dataset", required=True,
                        help="A dataset name (synthetic, kitti, nclt, kaist) or a store path.")(f)


def config_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--preset``, ``--config FILE`` and ``--set key=value`` (repeatable)."""
    f = click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
                     help="Override one config key, e.g. optim.lr=3e-4 (repeatable; a value replaces "
                          "the key's whole value).")(f)
    f = click.option("--config", "config_file", type=click.Path(dir_okay=False, path_type=Path),
                     help="A TOML or YAML config file applied on top of the preset.")(f)
    return click.option("--preset", type=click.Choice(["paper", "quick"]), default="paper",
                        show_default=True, help="Base settings: the paper's, or a few-minute CPU run.")(f)


def results_options(default_out: str) -> Decorator:
    """``--out DIR``, ``--cache DIR`` and ``--progress/--no-progress``: where an experiment
    writes, where its runs are cached, and its bars; ``default_out`` is shown in ``--out``'s help."""
    def decorate(f: Callable[..., Any]) -> Callable[..., Any]:
        f = progress_option(f)
        f = click.option("--cache", type=click.Path(file_okay=False, path_type=Path), default=None,
                         help="Folder of trained runs to reuse (default: <out>/runs).")(f)
        return click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
                            help=f"Folder for the files written (default: {default_out}).")(f)
    return decorate


def plan_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """``--dry-run`` (print the plan, train nothing) and ``--json``."""
    f = click.option("--json", "as_json", is_flag=True, help="Print JSON (the plan with --dry-run, else the results).")(f)
    return click.option("--dry-run", is_flag=True,
                        help="Print the plan, one entry per run with its estimated time here; train nothing.")(f)


def experiment_options(default_out: str) -> Decorator:
    """What every experiment command takes: ``--dataset``, the config options, the results
    options (``default_out`` shown in ``--out``'s help), ``--data-root``, ``--dry-run`` and
    ``--json``."""
    def decorate(f: Callable[..., Any]) -> Callable[..., Any]:
        for option in (plan_options, data_root_option, results_options(default_out), config_options, dataset_option):
            f = option(f)
        return f
    return decorate


def _budgets(_ctx: click.Context, _param: click.Parameter, value: str | None) -> tuple[float, ...]:
    if value is None:
        return ()
    found = []
    for item in (t.strip() for t in value.split(",") if t.strip()):
        try:
            budget = float(item)
        except ValueError:
            raise click.BadParameter(f"{item!r} is not a number (expected e.g. 1,4,10)") from None
        if not budget > 0 or budget in found:
            raise click.BadParameter(f"{item}: each budget must be a positive multiple, given once")
        found.append(budget)
    return tuple(found)


def _metrics(_ctx: click.Context, _param: click.Parameter, value: str | None) -> tuple[str, ...]:
    from msdpn_bench.metrics import check_extras

    return check_extras(tuple(dict.fromkeys(m.strip() for m in (value or "").split(",") if m.strip())))


#: ``--metrics bands,edges``: the opt-in metric groups, as columns of an experiment's tables.
metrics_option = click.option(
    "--metrics", default=None, callback=_metrics, metavar="LIST",
    help="Add metric groups to every evaluation and table: bands (RMSE by rows' distance from the laser's "
         "row), edges (iBims-1's depth-boundary errors), kitti-dc (the KITTI depth completion benchmark's "
         "RMSE, MAE, iRMSE, iMAE; the default on that dataset); e.g. bands,edges.")


#: ``--budgets 1,4,10``: learning curves (see :mod:`msdpn_bench.experiments.runner`).
budgets_option = click.option(
    "--budgets", default=None, callback=_budgets, metavar="B1,B2,...",
    help="Learning curves: train each row once, to the largest of these multiples of the preset's "
         "training samples (on every training frame, then more epochs), and evaluate it at each; "
         "writes curves.csv, curves.json and curves.png. A longer budget resumes the cached run.")

#: ``--seeds N``: each row with N seeds, shown as mean ± standard deviation.
seeds_option = click.option(
    "--seeds", type=click.IntRange(min=1), default=1, show_default=True,
    help="Train each row with N seeds (seed, seed+1, ...): tables show mean ± standard deviation, and "
         "claims are judged on the paired differences (Student's t).")


def echo_plan(entries: list[dict[str, Any]], as_json: bool) -> None:
    """Print a ``--dry-run`` plan: ``{"runs": [...]}`` as JSON, or a table."""
    from msdpn_bench.experiments.runner import format_plan

    click.echo(json.dumps({"runs": entries}, indent=2) if as_json else format_plan(entries))


def run_config(preset: str, config_file: Path | None, overrides: tuple[str, ...], dataset: DatasetHandle,
               **flags: Any) -> RunConfig:
    """The preset, the dataset's protocol, the file, the ``--set`` overrides, then the command's
    own flags (those given: top-level settings, e.g. ``input_method="proj-d"``)."""
    settings = {key: value for key, value in flags.items() if value is not None}
    return build_config(preset, config_file, overrides, protocol=protocol_for(dataset.name), settings=settings)


def default_out(dataset: DatasetHandle, preset: str, suffix: str = "") -> Path:
    """``results/<dataset>-<preset><suffix>``: where an experiment writes without ``--out``."""
    return Path("results") / f"{dataset.label}-{preset}{suffix}"


def echo_err(line: str) -> None:
    """A progress line, on stderr (stdout carries the command's result)."""
    click.echo(line, err=True)


def dataset(name: str, data_root: Path | None) -> DatasetHandle:
    """The dataset's handle; generating a synthetic one first says so on stderr."""
    from msdpn_data.catalog import open_dataset

    return open_dataset(name, data_root=data_root, echo=echo_err)
