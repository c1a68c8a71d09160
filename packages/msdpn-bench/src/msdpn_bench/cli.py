"""``msdpn-bench``: the runner behind the paper's experiments.

Every command takes a store path or a dataset name; names resolve under ``--data-root`` (or
``$MSDPN_DATA_ROOT``). User errors print one line and exit 1 (``--debug`` shows tracebacks).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click
from msdpn_data.cli.group import MsdpnGroup

from msdpn_bench.config import ConfigError, RunConfig, build_config, parse_override

INPUT_METHOD = click.Choice(["rgb", "proj-d", "ref-d"])


def _size(_ctx: click.Context, _param: click.Parameter, value: str | None) -> tuple[int, int] | None:
    if value is None:
        return None
    h, sep, w = value.lower().partition("x")
    if not sep or not h.isdigit() or not w.isdigit() or int(h) < 1 or int(w) < 1:
        raise click.BadParameter(f"{value!r}: expected HxW in pixels, e.g. 228x304")
    return int(h), int(w)


def _names(_ctx: click.Context, _param: click.Parameter, value: tuple[str, ...]) -> list[str] | None:
    """``--models a,b --models c`` -> ``["a", "b", "c"]``; nothing given -> ``None``."""
    names = [n.strip() for v in value for n in v.split(",") if n.strip()]
    return names or None


def _model_args(items: tuple[str, ...]) -> dict[str, Any]:
    args: dict[str, Any] = {}
    for item in items:
        path, value = parse_override(item)
        args[".".join(path)] = value
    return args


def data_root_option(f: Any) -> Any:
    """``--data-root DIR`` (env ``MSDPN_DATA_ROOT``): where named datasets live."""
    return click.option("--data-root", type=click.Path(file_okay=False, path_type=Path),
                        envvar="MSDPN_DATA_ROOT", show_envvar=True, default=None,
                        help="Folder of the named datasets' stores.")(f)


def config_options(f: Any) -> Any:
    """``--preset``, ``--config FILE`` and ``--set key=value`` (repeatable)."""
    f = click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
                     help="Override one config key, e.g. optim.lr=3e-4 (repeatable).")(f)
    f = click.option("--config", "config_file", type=click.Path(dir_okay=False, path_type=Path),
                     help="A TOML or YAML config file applied on top of the preset.")(f)
    return click.option("--preset", type=click.Choice(["paper", "quick"]), default="paper",
                        show_default=True, help="Base settings: the paper's, or a few-minute CPU run.")(f)


@click.group(cls=MsdpnGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="msdpn-bench")
def main() -> None:
    """Profile, train, evaluate and compare depth models on msdpn stores."""


@main.command("profile")
@click.option("--model", "models", multiple=True, callback=_names, help="Model(s) to profile (default: all).")
@click.option("--size", default="228x304", show_default=True, callback=_size, help="Input size HxW.")
@click.option("--input-method", type=INPUT_METHOD, default=None,
              help="Input method (default: proj-d where the model takes it).")
@click.option("--arg", "model_args", multiple=True, metavar="KEY=VALUE",
              help="A builder argument for every model profiled, e.g. stages=4.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON records instead of a table.")
def profile_cmd(models: list[str] | None, size: tuple[int, int], input_method: str | None,
                model_args: tuple[str, ...], as_json: bool) -> None:
    """Params and MACs (the paper's "FLOPs") of registered models; needs no data."""
    from msdpn_bench.profile import profile_many, profile_table

    rows = profile_many(models, size, input_method, _model_args(model_args))
    if as_json:
        click.echo(json.dumps([r.as_json() for r in rows], indent=2))
    else:
        click.echo(profile_table(rows), nl=False)


def _run_config(preset: str, config_file: Path | None, overrides: tuple[str, ...], **flags: Any) -> RunConfig:
    extra = [f"{key}={json.dumps(value)}" for key, value in flags.items() if value is not None]
    return build_config(preset, config_file, list(overrides) + extra)


@main.command("train")
@click.option("--dataset", required=True, help="A dataset name (synthetic, kitti, nclt, kaist) or a store path.")
@click.option("--model", default=None, help="Registered model name (default: the preset's, msdpn).")
@click.option("--input-method", type=INPUT_METHOD, default=None, help="rgb, proj-d or ref-d (default: ref-d).")
@config_options
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Run folder (default: runs/<dataset>/<model>-<input method>).")
@click.option("--init-from", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Start from this checkpoint's weights (same model and input method).")
@click.option("--resume", is_flag=True, help="Continue the run in --out from its last checkpoint.")
@click.option("--weights", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A local torchvision ImageNet ResNet checkpoint for the encoder(s).")
@click.option("--seed", type=int, default=None, help="Seed (default: the preset's, 0).")
@click.option("--device", default=None, help="auto, cpu, cuda or cuda:N.")
@click.option("--no-progress", is_flag=True, help="No progress bar (epoch lines only).")
@data_root_option
def train_cmd(dataset: str, model: str | None, input_method: str | None, preset: str,
              config_file: Path | None, overrides: tuple[str, ...], out: Path | None,
              init_from: Path | None, resume: bool, weights: Path | None, seed: int | None,
              device: str | None, no_progress: bool, data_root: Path | None) -> None:
    """Train one model with one input method; writes checkpoints and a JSONL log into --out."""
    from msdpn_bench.train import LAST, train

    cfg = _run_config(preset, config_file, overrides, model=model, input_method=input_method,
                      seed=seed, device=device, weights=str(weights) if weights else None)
    if out is None:
        out = Path("runs") / Path(dataset).stem / f"{cfg['model']}-{cfg['input_method']}"
    if (out / LAST).is_file() and not resume:
        raise ConfigError(f"{out}: already holds a run; pass --resume to continue it or choose another --out")
    if resume and init_from is not None:
        raise ConfigError("--resume continues a run, --init-from starts a new one: pass only one")
    result = train(cfg, dataset, out, resume=resume, init_from=init_from, data_root=data_root,
                   progress=not no_progress)
    click.echo(f"{result.epochs} epochs done, {result.samples_per_s:.1f} samples/s; checkpoint {result.checkpoint}")


@main.command("evaluate")
@click.option("--dataset", required=True, help="A dataset name or a store path.")
@click.option("--checkpoint", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="A checkpoint written by msdpn-bench train.")
@click.option("--split", default=None, help="Split to evaluate (default: the run's, test).")
@click.option("--per-image", is_flag=True, help="Average per-image metrics instead of pooling all pixels.")
@click.option("--batch-size", type=int, default=None, help="Evaluation batch size.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
@click.option("--device", default="auto", show_default=True)
@data_root_option
def evaluate_cmd(dataset: str, checkpoint: Path, split: str | None, per_image: bool,
                 batch_size: int | None, as_json: bool, device: str, data_root: Path | None) -> None:
    """RMSE, REL and delta1-3 of a checkpoint, overall and per sequence; units stated."""
    from msdpn_bench.evaluate import evaluate

    result = evaluate(checkpoint, dataset, split=split, mode="images" if per_image else "pixels",
                      batch_size=batch_size, data_root=data_root, device=device, progress=not as_json)
    click.echo(result.to_json() if as_json else result.to_text(), nl=False)


@main.command("compare")
@click.option("--dataset", required=True, help="A dataset name or a store path.")
@config_options
@click.option("--models", multiple=True, callback=_names, help="Models, comma-separated or repeated.")
@click.option("--input-methods", multiple=True, callback=_names, help="Input methods, comma-separated or repeated.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Folder for the table files (default: results/<dataset>-<preset>).")
@click.option("--cache", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Folder of trained runs to reuse (default: <out>/runs).")
@click.option("--no-progress", is_flag=True, help="No progress bars.")
@data_root_option
def compare_cmd(dataset: str, preset: str, config_file: Path | None, overrides: tuple[str, ...],
                models: list[str] | None, input_methods: list[str] | None, out: Path | None,
                cache: Path | None, no_progress: bool, data_root: Path | None) -> None:
    """Train (or reuse) every model x input method, evaluate, write the paper's Table III."""
    from msdpn_bench.compare import OUTPUTS, compare

    for method in input_methods or []:
        if method not in ("rgb", "proj-d", "ref-d"):
            raise ConfigError(f"--input-methods: {method!r} is not rgb, proj-d or ref-d")
    cfg = build_config(preset, config_file, overrides)
    out = out or Path("results") / f"{Path(dataset).stem}-{preset}"
    table = compare(cfg, dataset, out, models=models, input_methods=input_methods, cache=cache,
                    data_root=data_root, progress=not no_progress,
                    echo=lambda line: click.echo(line, err=True))
    click.echo(table.to_markdown(), nl=False)
    click.echo(f"wrote {', '.join(str(out / name) for name in OUTPUTS)}", err=True)


# ablation, sweep-dropout, predict, export, plugins: built on the options above
from msdpn_bench.commands import add_commands  # noqa: E402

add_commands(main)

if __name__ == "__main__":
    main()
