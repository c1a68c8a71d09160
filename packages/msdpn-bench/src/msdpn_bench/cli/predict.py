"""``msdpn-bench predict``: dense depth for one frame (files, a store frame) or for many (a
recording, a range or split of a store)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
from msdpn_core.camera import size_text
from msdpn_core.errors import MsdpnError
from msdpn_data.cli.options import topic_options

from msdpn_bench.cli import options as opt

if TYPE_CHECKING:
    from msdpn_data.handle import DatasetHandle

    from msdpn_bench.predict import Predictor
    from msdpn_bench.predict.sources import BagFrames, StoreFrames


@click.command("predict")
@click.option("--checkpoint", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A checkpoint written by msdpn-bench train.")
@click.option("--onnx", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Instead: an ONNX file written by msdpn-bench export, run with onnxruntime.")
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
              help="The rig file (docs/rig-file.md); with --bag it replaces /tf_static and CameraInfo.")
@click.option("--gt", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Optional ground truth for --image: a 16-bit PNG of millimetres.")
@click.option("--bag", "bags", multiple=True, type=click.Path(path_type=Path),
              help="A recording: a ROS 1 .bag, a ROS 2 bag folder or an .mcap file (repeatable: the "
                   ".bag files of one recording split over several).")
@topic_options(prefix="With --bag: ")
@click.option("--tolerance-ms", type=click.FloatRange(min=0.0), default=12.5, show_default=True,
              help="With --bag: the largest image-to-scan time difference; images without a scan that "
                   "close are skipped (stderr says the tolerance that would pair them).")
@click.option("--clock", type=click.Choice(["header", "bag"]), default="header", show_default=True,
              help="With --bag: pair on header stamps, or on the times the bag recorded the messages.")
@click.option("--strict", is_flag=True,
              help="With --bag: refuse an MCAP cut off mid-write instead of reading its complete messages.")
@click.option("--store", default=None, help="Instead of files: a store path or dataset name ...")
@click.option("--frame", type=int, default=None, help="... and a frame index in it.")
@click.option("--frames", default=None, metavar="A:B",
              help="Many frames: A to B-1 of the store or of the recording's images (either may be left out).")
@click.option("--split", default=None, help="Many frames: every frame of this split of the store.")
@click.option("--size", "render_size", default=None, callback=opt.size,
              help="Run the model at HxW, height first (default: the checkpoint's training size, which it "
                   "knows; with --weights the image's).")
@opt.output_size_option
@click.option("--stretch", is_flag=True,
              help="Allow a --size of another aspect ratio than the frame's (after any crop): the image is "
                   "stretched, fx and fy scale apart.")
@click.option("--out", type=click.Path(path_type=Path), default=Path("prediction"), show_default=True,
              help="Output: a folder, or for many frames X.mcap (ROS 2) or X.bag (ROS 1).")
@click.option("--npy", is_flag=True, help="Many frames into a folder: also depth_m/NNNNNN.npy (float32 metres).")
@click.option("--device", default="cpu", show_default=True, help="cpu, cuda or auto.")
@click.option("--precision", type=click.Choice(["auto", "fp32", "bf16", "int8"]), default=None,
              help="fp32, bf16 (where the CPU has AVX512_BF16 or AMX), int8 (an --onnx file of export "
                   "--quantize int8), or auto: the fastest that agrees with fp32, timed on the first frames "
                   "(the default for many frames; one frame: as the weights are).")
@opt.progress_option
@opt.data_root_option
def command(checkpoint: Path | None, onnx: Path | None, model: str | None, weights: Path | None,
            input_method: str | None, args: tuple[str, ...], image: Path | None, scan: Path | None,
            rig: Path | None, gt: Path | None, bags: tuple[Path, ...], image_topic: str | None,
            scan_topic: str | None, camera_info_topic: str | None, tolerance_ms: float, clock: str, strict: bool,
            store: str | None,
            frame: int | None, frames: str | None, split: str | None, render_size: tuple[int, int] | None,
            output_size: str | None, stretch: bool, out: Path, npy: bool, device: str, precision: str | None,
            progress: bool,
            data_root: Path | None) -> None:
    """Dense depth for one frame (16-bit PNG in mm, .npy in m, a side-by-side picture), or for
    every frame of a recording or a store (MCAP, ROS 1 bag or a folder, and a summary)."""

    from msdpn_bench.predict import sources as src
    from msdpn_bench.predict.outputs import write_outputs

    check_weights_source(checkpoint, model, weights, onnx)
    output_size = output_size or "camera"
    started = time.perf_counter()
    weights_from = {"checkpoint": checkpoint, "onnx": onnx, "model": model, "weights": weights,
                    "input_method": input_method, "args": args, "size": render_size, "device": device,
                    "precision": precision or "auto"}
    if check_stream_source(bags, store, frame, frames, split, (image, scan, gt)):
        if bags:
            from msdpn_data.ros.bag import RosbagOptions

            options = RosbagOptions(image_topic=image_topic, scan_topic=scan_topic,
                                    camera_info_topic=camera_info_topic, rig=rig.resolve() if rig else None,
                                    tolerance=tolerance_ms / 1e3, clock=clock)
            source = src.BagFrames(bags, options, parse_frames(frames) if frames else (None, None), strict)
            notes, dataset = source.notes, None
        else:
            if rig is not None:
                raise MsdpnError("--rig is for --bag and --image (a store holds its rig)")
            dataset = opt.dataset(store, data_root)
            source = src.StoreFrames(dataset, parse_frames(frames) if frames else None, split)
            notes = []
        held = HeldLines()  # auto's line, until every check has passed
        predictor = _predictor(weights_from, source.camera_size, dataset, held)
        if render_size is not None and not stretch and predictor.config.data.crop is None:
            opt.check_aspect_of_size(source.camera_size, render_size)
        _stream(predictor, source, out, npy, output_size, progress, started,
                [*notes, *held.release(), *size_warning(predictor)])
        return
    check_frame_source(image, scan, rig, gt, store, frame)
    weights_from["precision"] = precision
    dataset = opt.dataset(store, data_root) if store is not None else None
    one = src.frame_from_store(dataset, frame) if dataset is not None else src.frame_from_files(image, scan, rig, gt)
    predictor = _predictor(weights_from, one.rig.camera.size, dataset, opt.echo_err)
    result = predictor.predict_frame(one)
    if render_size is not None and not stretch:
        opt.check_aspect(one.rig.camera, result.camera)
    for line in size_warning(predictor):
        opt.echo_err(line)
    depth = result.at(output_size)[0]
    paths = write_outputs(out, predictor, result, output_size)
    ran = ("the model's size" if output_size == "model"
           else f"the camera's size; the model ran at {size_text(predictor.config.size)}")
    click.echo(f"{one.name}: depth {size_text(depth.shape)} ({ran}), "
               f"{float(depth.min()):.3f}..{float(depth.max()):.3f} m; wrote {', '.join(map(str, paths))}")


def _predictor(w: dict[str, Any], native: tuple[int, int], dataset: DatasetHandle | None,
               log: Callable[[str], None]) -> Predictor:
    """The predictor of ``--checkpoint``, ``--onnx`` or ``--model`` with ``--weights`` (bare
    weights render at the frames' own size ``native`` unless ``--size`` says otherwise); bare
    weights, which record no depth range, are clamped to the store's; ``log`` gets
    ``--precision auto``'s lines."""
    from msdpn_bench.predict.loading import load_predictor, predictor_from_weights, with_precision
    from msdpn_bench.run_models import check_input_size

    if w["model"] is None:
        predictor = load_predictor(w["checkpoint"], w["onnx"], device=w["device"], size=w["size"],
                                   precision=w["precision"], log=log)
    else:
        predictor = with_precision(predictor_from_weights(w["model"], w["weights"], w["input_method"], w["size"],
                                                          opt.model_args(w["args"]), default_size=native,
                                                          device=w["device"]), w["precision"], log)
    check_input_size(predictor.config.model, predictor.config.size, "--size" if w["size"] else "the render size")
    if predictor.depth_range is None and dataset is not None:
        predictor.depth_range = dataset.depth_range
    return predictor


class HeldLines:
    """A log that holds its lines until :meth:`release` (so that an error before then stays one
    line), then says each line at once on stderr."""

    def __init__(self) -> None:
        self.lines: list[str] | None = []

    def __call__(self, line: str) -> None:
        if self.lines is None:
            opt.echo_err(line)
        else:
            self.lines.append(line)

    def release(self) -> list[str]:
        """The lines held; from now on each is said as it comes."""
        lines, self.lines = self.lines or [], None
        return lines


def size_warning(predictor: Predictor) -> list[str]:
    """The one warning when the model runs at another size than it was trained at (``--size``),
    naming both; said once every check has passed, so that an error stays one line."""
    trained, size = predictor.trained_size, tuple(predictor.config.size)
    if trained is None or size == tuple(trained):
        return []
    return [f"warning: --size {size_text(size)} differs from {predictor.source}'s training size, {size_text(trained)}: "
            f"the model sees the scene at a scale it did not learn; leave --size out to run it at "
            f"{size_text(trained)} (the depth comes out at the camera's size either way)"]


def _stream(predictor: Predictor, source: BagFrames | StoreFrames, out: Path, npy: bool, output_size: str,
            progress: bool, started: float, notes: Sequence[str]) -> None:
    """Many frames into an MCAP, a bag or a folder, and the summary beside them; ``notes`` (a
    recording's: the topics and transports taken, the rates, the offsets) on stderr first,
    once nothing can fail in one line any more."""
    from msdpn_bench.predict import run as predict_run
    from msdpn_bench.predict import writers as predict_writers

    writer = predict_writers.open_writer(out, npy=npy, scale=predictor.depth_range, output_size=output_size)
    for line in notes:
        opt.echo_err(line)
    summary = predict_run.run(predictor, source, writer, progress=progress, echo=opt.echo_err,
                              setup_s=time.perf_counter() - started)
    click.echo(predict_run.summary_line(summary))
    opt.echo_err(f"wrote {writer.path} and {writer.summary_path}")
    code = predict_run.exit_code(summary)
    if code:
        raise SystemExit(code)


# ---- which flags go together ---------------------------------------------------------------

def check_weights_source(checkpoint: Path | None, model: str | None, weights: Path | None,
                         onnx: Path | None = None) -> None:
    """Exactly one of ``--checkpoint``, ``--onnx``, or ``--model`` with ``--weights``."""
    if onnx is not None and (checkpoint is not None or model is not None or weights is not None):
        raise MsdpnError("pass either --onnx or --checkpoint (or --model with --weights), not both")
    if onnx is not None:
        return
    if checkpoint is not None and (model is not None or weights is not None):
        raise MsdpnError("pass either --checkpoint or --model with --weights, not both")
    if checkpoint is None and (model is None or weights is None):
        raise MsdpnError("pass --checkpoint CKPT, --onnx FILE, or --model NAME with --weights PATH")


def check_frame_source(image: Path | None, scan: Path | None, rig: Path | None, gt: Path | None,
                       store: str | None, frame: int | None) -> None:
    """Either ``--image``, ``--scan`` and ``--rig`` (and maybe ``--gt``), or ``--store`` and ``--frame``."""
    files = (image, scan, rig)
    if store is not None or frame is not None:
        if store is None or frame is None or any(f is not None for f in (*files, gt)):
            raise MsdpnError("pass --store with --frame (or with --frames A:B or --split NAME for many "
                             "frames), or --image, --scan and --rig (and --gt)")
    elif any(f is None for f in files):
        raise MsdpnError("pass --image, --scan and --rig (or --store and --frame; --bag or --store with "
                         "--frames for many frames)")


def check_stream_source(bags: Sequence[Path], store: str | None, frame: int | None, frames: str | None,
                        split: str | None, files: Sequence[Path | None]) -> bool:
    """True when the flags ask for many frames: ``--bag`` (with ``--frames``), or ``--store``
    with ``--frames`` or ``--split``; refuses flags of the other sources mixed in (``files``:
    ``--image``, ``--scan``, ``--gt``)."""
    if not bags and frames is None and split is None:
        return False
    if bags and store is not None:
        raise MsdpnError("pass either --bag or --store, not both")
    if frame is not None:
        raise MsdpnError("--frame picks one frame of a store; for many frames pass --frames A:B")
    if any(f is not None for f in files):
        raise MsdpnError("--image, --scan and --gt give one frame; --bag and --store with --frames give many")
    if bags and split is not None:
        raise MsdpnError("--split picks frames of a store; a recording takes --frames A:B")
    if store is not None and frames is not None and split is not None:
        raise MsdpnError("pass --frames A:B or --split NAME with --store, not both")
    if not bags and store is None:
        raise MsdpnError("--frames and --split need a source: --bag PATH or --store NAME|PATH")
    return True


def parse_frames(text: str) -> tuple[int | None, int | None]:
    """``"A:B"`` -> ``(A, B)``: frames A to B-1; either may be left out (``":100"``, ``"50:"``)."""
    start, sep, stop = text.partition(":")
    try:
        if not sep:
            raise ValueError
        bounds = tuple(int(v) if v.strip() else None for v in (start, stop))
    except ValueError:
        raise MsdpnError(f"--frames {text!r}: expected A:B (frames A to B-1; e.g. 0:100, :100 or 50:)") from None
    if any(b is not None and b < 0 for b in bounds):
        raise MsdpnError(f"--frames {text!r}: frame numbers start at 0")
    return bounds  # type: ignore[return-value]
