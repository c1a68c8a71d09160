"""The commands that reproduce the rest of the paper and take a model to a robot: ``ablation``,
``sweep-dropout``, ``predict``, ``export`` and ``plugins``.

:func:`add_commands` is called at the end of ``msdpn_bench.cli``: the commands share that
module's options (``--preset``/``--config``/``--set``, ``--data-root``, ``HxW`` sizes), taken
from the module that defines the group, so this works when the CLI runs as ``python -m`` too.
Heavy modules are imported inside each command, so ``--help`` stays fast.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from msdpn_bench.config import build_config


def add_commands(group: click.Group) -> None:
    """Add the five commands to ``group`` (the ``msdpn-bench`` group of ``msdpn_bench.cli``)."""
    cli = sys.modules[group.callback.__module__]  # type: ignore[union-attr]
    config_options, data_root_option = cli.config_options, cli.data_root_option
    names, size = cli._names, cli._size

    @group.command("ablation")
    @click.option("--dataset", required=True, help="A dataset name (synthetic, kitti, nclt, kaist) or a store path.")
    @click.option("--table", type=click.Choice(["loss", "csfa"]), required=True,
                  help="loss: Table I (loss x input method); csfa: Table II (stages x CSFA).")
    @config_options
    @click.option("--input-methods", multiple=True, callback=names,
                  help="Table I: proj-d,ref-d (default both); Table II: one (default ref-d).")
    @click.option("--rows", multiple=True, callback=names,
                  help="Only these rows, e.g. liao-ref-d or 1,2-conv (default all).")
    @click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
                  help="Folder for the table files (default: results/<dataset>-<preset>).")
    @click.option("--cache", type=click.Path(file_okay=False, path_type=Path), default=None,
                  help="Folder of trained runs to reuse (default: <out>/runs).")
    @click.option("--no-progress", is_flag=True, help="No progress bars.")
    @data_root_option
    def ablation_cmd(dataset: str, table: str, preset: str, config_file: Path | None,
                     overrides: tuple[str, ...], input_methods: list[str] | None, rows: list[str] | None,
                     out: Path | None, cache: Path | None, no_progress: bool, data_root: Path | None) -> None:
        """Train (or reuse) and evaluate the msdpn variants of the paper's Table I or II."""
        from msdpn_bench.ablation import ablation, outputs

        cfg = build_config(preset, config_file, overrides)
        out = out or Path("results") / f"{Path(dataset).stem}-{preset}"
        result = ablation(cfg, dataset, table, out, input_methods=input_methods, rows=rows, cache=cache,
                          data_root=data_root, progress=not no_progress,
                          echo=lambda line: click.echo(line, err=True))
        click.echo(result.to_markdown(), nl=False)
        click.echo(f"wrote {', '.join(str(out / name) for name in outputs(table))}", err=True)

    @group.command("sweep-dropout")
    @click.option("--dataset", required=True, help="A dataset name or a store path.")
    @config_options
    @click.option("--model", default=None, help="Registered model (default: the preset's).")
    @click.option("--keep-ratios", default="1.0,0.75,0.5,0.25,0.1", show_default=True,
                  help="Shares of the scan's beams kept, comma-separated.")
    @click.option("--input-methods", multiple=True, callback=names, help="Default: proj-d,ref-d.")
    @click.option("--decimate-deg", type=float, default=None,
                  help="First keep every k-th beam, this many degrees apart (1.0: an LDS-01 from a UST-20LX).")
    @click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
                  help="Folder for the CSV, JSON and plots (default: results/<dataset>-<preset>-dropout).")
    @click.option("--cache", type=click.Path(file_okay=False, path_type=Path), default=None,
                  help="Folder of trained runs to reuse (default: <out>/runs).")
    @click.option("--device", default="auto", show_default=True)
    @click.option("--no-progress", is_flag=True, help="No progress bars.")
    @data_root_option
    def sweep_cmd(dataset: str, preset: str, config_file: Path | None, overrides: tuple[str, ...],
                  model: str | None, keep_ratios: str, input_methods: list[str] | None,
                  decimate_deg: float | None, out: Path | None, cache: Path | None, device: str,
                  no_progress: bool, data_root: Path | None) -> None:
        """RMSE and delta1 against the scan keep ratio, proj-d vs ref-d (the paper's Figure 4)."""
        from msdpn_bench.sweep import OUTPUTS, parse_keep_ratios, sweep_dropout

        ratios = parse_keep_ratios(keep_ratios)
        cfg = build_config(preset, config_file, overrides)
        out = out or Path("results") / f"{Path(dataset).stem}-{preset}-dropout"
        points = sweep_dropout(cfg, dataset, out, keep_ratios=ratios,
                               input_methods=input_methods or ("proj-d", "ref-d"), model=model,
                               decimate_deg=decimate_deg, cache=cache, data_root=data_root, device=device,
                               progress=not no_progress, echo=lambda line: click.echo(line, err=True))
        click.echo(f"input_method,keep_ratio,rmse [{points[0].rmse_units}],delta1 [%]")
        for p in points:
            click.echo(f"{p.input_method},{p.keep_ratio:g},{p.rmse:.4g},{p.delta1:.2f}")
        click.echo(f"wrote {', '.join(str(out / name) for name in OUTPUTS)}", err=True)

    @group.command("predict")
    @click.option("--checkpoint", type=click.Path(dir_okay=False, path_type=Path), default=None,
                  help="A checkpoint written by msdpn-bench train.")
    @click.option("--model", default=None, help="A registered model, with --weights instead of --checkpoint.")
    @click.option("--weights", type=click.Path(dir_okay=False, path_type=Path), default=None,
                  help="Its state dict: .safetensors, or .pt/.pth (loaded with weights_only).")
    @click.option("--input-method", type=cli.INPUT_METHOD, default=None,
                  help="With --model: rgb, proj-d or ref-d (default: the model's).")
    @click.option("--arg", "model_args", multiple=True, metavar="KEY=VALUE",
                  help="With --model: a builder argument, e.g. stages=1 (repeatable).")
    @click.option("--image", type=click.Path(dir_okay=False, path_type=Path), default=None,
                  help="An 8-bit colour image of the rig camera's size.")
    @click.option("--scan", type=click.Path(dir_okay=False, path_type=Path), default=None,
                  help="The scan: .csv/.txt, .npy or .json ranges in metres (docs/predict-export.md).")
    @click.option("--rig", type=click.Path(dir_okay=False, path_type=Path), default=None,
                  help="The rig file (docs/rig-file.md).")
    @click.option("--gt", type=click.Path(dir_okay=False, path_type=Path), default=None,
                  help="Optional ground truth for --image: a 16-bit PNG of millimetres.")
    @click.option("--store", default=None, help="Instead of files: a store path or dataset name ...")
    @click.option("--frame", type=int, default=None, help="... and a frame index in it.")
    @click.option("--size", default=None, callback=size,
                  help="Render at HxW (default: the checkpoint's training size; with --weights the image's).")
    @click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("prediction"),
                  show_default=True, help="Output folder.")
    @data_root_option
    def predict_cmd(checkpoint: Path | None, model: str | None, weights: Path | None, input_method: str | None,
                    model_args: tuple[str, ...], image: Path | None, scan: Path | None, rig: Path | None,
                    gt: Path | None, store: str | None, frame: int | None, size: tuple[int, int] | None,
                    out: Path, data_root: Path | None) -> None:
        """Dense depth for one frame: 16-bit PNG (mm), .npy (m) and a side-by-side picture."""
        from msdpn_bench import data as bench_data
        from msdpn_bench import predict as p

        p.check_weights_source(checkpoint, model, weights)
        p.check_frame_source(image, scan, rig, gt, store, frame)
        store_path = bench_data.resolve(store, data_root) if store is not None else None
        if checkpoint is not None:
            predictor = p.predictor_from_checkpoint(checkpoint, size)
        else:
            predictor = p.predictor_from_weights(model, weights, input_method, size, cli._model_args(model_args),
                                                 default_size=p.native_size(store_path, frame, rig))
        if store_path is not None:
            sample = p.sample_from_store(predictor, store_path, frame)
        else:
            sample = p.sample_from_files(predictor, image, scan, rig, gt)
        depth = p.predict_sample(predictor, sample)
        paths = p.write_outputs(out, predictor, sample, depth)
        click.echo(f"{sample.name}: depth {depth.shape[0]}x{depth.shape[1]}, "
                   f"{float(depth.min()):.3f}..{float(depth.max()):.3f} m; wrote {', '.join(map(str, paths))}")

    @group.command("export")
    @click.option("--checkpoint", required=True, type=click.Path(dir_okay=False, path_type=Path),
                  help="A checkpoint written by msdpn-bench train.")
    @click.option("--format", "fmt", type=click.Choice(["onnx", "torchscript"]), required=True)
    @click.option("--out", required=True, type=click.Path(path_type=Path), help="The file to write.")
    def export_cmd(checkpoint: Path, fmt: str, out: Path) -> None:
        """ONNX or TorchScript with dynamic batch, height and width; checked against PyTorch."""
        from msdpn_bench.export import export

        result = export(checkpoint, fmt, out)
        shape = "x".join(map(str, result.check_shape))
        click.echo(f"wrote {result.path} (inputs {', '.join(result.inputs)}; output prediction in metres); "
                   f"max |{fmt} - torch| = {result.max_abs_diff:.2e} m on a {shape} check input")

    @group.command("plugins")
    @click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
    def plugins_cmd(as_json: bool) -> None:
        """The installed model plugins, their versions and models, and any that failed to load."""
        from msdpn_bench.plugins import as_json as to_json
        from msdpn_bench.plugins import as_text, load_report

        report = load_report()
        if as_json:
            click.echo(json.dumps(to_json(report), indent=2))
        else:
            click.echo(as_text(report), nl=False)
