"""``msdpn-bench predict``: dense depth for one frame, from files or from a store."""

from __future__ import annotations

from pathlib import Path

import click

from msdpn_bench.cli import options as opt


@click.command("predict")
@click.option("--checkpoint", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A checkpoint written by msdpn-bench train.")
@click.option("--model", default=None, help="A registered model, with --weights instead of --checkpoint.")
@click.option("--weights", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Its state dict: .safetensors, or .pt/.pth (loaded with weights_only).")
@click.option("--input-method", type=opt.INPUT_METHOD, default=None,
              help="With --model: rgb, proj-d or ref-d (default: the model's).")
@click.option("--arg", "args", multiple=True, metavar="KEY=VALUE",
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
@click.option("--size", "render_size", default=None, callback=opt.size,
              help="Render at HxW, height first (default: the checkpoint's training size; with --weights the "
                   "image's).")
@click.option("--stretch", is_flag=True,
              help="Allow a --size of another aspect ratio than the frame's (after any crop): the image is "
                   "stretched, fx and fy scale apart.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=Path("prediction"),
              show_default=True, help="Output folder.")
@opt.data_root_option
def command(checkpoint: Path | None, model: str | None, weights: Path | None, input_method: str | None,
            args: tuple[str, ...], image: Path | None, scan: Path | None, rig: Path | None,
            gt: Path | None, store: str | None, frame: int | None, render_size: tuple[int, int] | None,
            stretch: bool, out: Path, data_root: Path | None) -> None:
    """Dense depth for one frame: 16-bit PNG (mm), .npy (m) and a side-by-side picture."""

    from msdpn_core.calibration import read_rig

    from msdpn_bench import predict as p
    from msdpn_bench.models import check_input_size

    p.check_weights_source(checkpoint, model, weights)
    p.check_frame_source(image, scan, rig, gt, store, frame)
    dataset = opt.dataset(store, data_root) if store is not None else None
    if checkpoint is not None:
        predictor = p.predictor_from_checkpoint(checkpoint, render_size)
    else:
        predictor = p.predictor_from_weights(model, weights, input_method, render_size, opt.model_args(args),
                                             default_size=p.native_size(dataset, frame, rig))
    check_input_size(predictor.config.model, predictor.config.size, "--size" if render_size else "the render size")
    if dataset is not None:
        if predictor.depth_range is None:  # bare weights record none: the store's range
            predictor.depth_range = dataset.depth_range
        sample = p.sample_from_store(predictor, dataset, frame)
    else:
        sample = p.sample_from_files(predictor, image, scan, rig, gt)
    if render_size is not None and not stretch:
        source = dataset.store[frame].camera if dataset is not None else read_rig(rig).camera
        opt.check_aspect(source, sample.camera)
    depth = p.predict_sample(predictor, sample)
    paths = p.write_outputs(out, predictor, sample, depth)
    click.echo(f"{sample.name}: depth {depth.shape[0]}x{depth.shape[1]}, "
               f"{float(depth.min()):.3f}..{float(depth.max()):.3f} m; wrote {', '.join(map(str, paths))}")
