"""Generate every picture of the documentation: docs/img/ from a tiny synthetic store, and with
``--results`` the measured ones of docs/results/.

    .venv/bin/python scripts/docs_figures.py            # rewrites docs/img/*.png
    .venv/bin/python scripts/docs_figures.py --out DIR  # writes them elsewhere (tests do)
    .venv/bin/python scripts/docs_figures.py --results  # and docs/results/: the learning curves
                                                        # from their JSON, quick-comparison.png
                                                        # from the main job (trains, or reuses
                                                        # results/quick/runs: --runs DIR)

Everything comes from the code the docs describe: the store is written by ``msdpn-data synth``'s
generator, ``proj-d`` and ``ref-d`` by msdpn_core, dropout by ``msdpn_core.dropout``; the learning
curves by ``msdpn_bench.report.curves`` from the points their runs measured, the comparison by
``msdpn-bench compare --dataset synthetic --preset quick`` itself. The output is deterministic for
a given matplotlib version (fixed seed, no timestamps in the PNG metadata).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no display

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from msdpn_core import (  # noqa: E402
    LaserScan,
    RigidTransform,
    decimate_scan,
    project_scan,
    projected_depth,
    random_beam_dropout,
    reference_depth,
)
from msdpn_data.store import Frame, open_store  # noqa: E402
from msdpn_data.synthetic import SynthConfig, write_synthetic  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
IMG = ROOT / "docs" / "img"
RESULTS = ROOT / "docs" / "results"
#: The main job's output folder (docs/reproducing.md), whose runs the comparison reuses.
MAIN_JOB = ROOT / "results" / "quick"

#: The tiny store: one test sequence of a few frames at the paper's 304x228 input size.
SYNTH = SynthConfig(frames=0, test_frames=8, seed=6, sequences_per_scene=1, min_length=8, max_length=8)
#: The frame shown: a corridor with a door, a box and depths from 1 to 20 m.
FRAME = 2
#: The PNG metadata matplotlib writes by default includes its version; keep files reproducible.
PNG_META = {"Software": None}
CMAP = "turbo"


def synthetic_frame(workdir: Path) -> Frame:
    """Generate the tiny store under ``workdir`` and return the frame shown in the docs."""
    path = workdir / "docs-figures.h5"
    write_synthetic(SYNTH, path, progress=False)
    return open_store(path)[FRAME]


def _depth_panel(ax: Axes, depth: np.ndarray, title: str, vmax: float, *, dots: bool = False):
    """Show an (H, W) metres depth image, 0 = no value drawn white; returns the mappable."""
    shown = np.ma.masked_equal(depth, 0.0)
    cmap = plt.get_cmap(CMAP).with_extremes(bad="white")
    if dots:  # a few hundred pixels: draw each as a marker so it is visible at page scale
        v, u = np.nonzero(depth)
        ax.imshow(np.ones_like(depth), cmap="gray", vmin=0, vmax=1)
        im = ax.scatter(u, v, c=depth[v, u], s=4, cmap=cmap, vmin=0, vmax=vmax, linewidths=0)
    else:
        im = ax.imshow(shown, cmap=cmap, vmin=0, vmax=vmax, interpolation="nearest")
    ax.set_title(title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
    return im


def input_methods_figure(frame: Frame, out: Path) -> None:
    """RGB with the scan overlaid, ``proj-d``, ``ref-d`` and the ground truth, one colour scale."""
    proj = projected_depth(frame.scan, frame.camera, frame.laser_to_camera)
    ref = reference_depth(frame.scan, frame.camera, frame.laser_to_camera, gravity=frame.gravity)
    vmax = float(np.percentile(frame.depth[frame.depth > 0], 98))
    fig, axes = plt.subplots(2, 2, figsize=(7.2, 5.9), layout="constrained")
    ax = axes[0, 0]
    ax.imshow(frame.rgb)
    hits = project_scan(frame.scan, frame.camera, frame.laser_to_camera)
    ax.scatter(hits.u, hits.v, c=hits.depth, s=3, cmap=CMAP, vmin=0, vmax=vmax, linewidths=0)
    ax.set_title(f"RGB with the projected scan ({len(hits)} beams in view)", fontsize=8)
    ax.set_xticks([])
    ax.set_yticks([])
    _depth_panel(axes[0, 1], proj, f"proj-d: {np.count_nonzero(proj)} pixels", vmax, dots=True)
    _depth_panel(axes[1, 0], ref, f"ref-d: {100 * np.mean(ref > 0):.0f} % of pixels", vmax)
    im = _depth_panel(axes[1, 1], frame.depth, "ground truth (ray-cast depth)", vmax)
    fig.colorbar(im, ax=axes, shrink=0.6, label=f"depth, camera z [m] ({CMAP})")
    fig.savefig(out, dpi=110, metadata=PNG_META)
    plt.close(fig)


def scan_topdown_figure(frame: Frame, out: Path, max_gap: float = 0.3) -> None:
    """The scan from above in the laser frame: the polyline ref-d extrudes, its breaks, the
    camera's field of view."""
    scan = frame.scan
    pts = scan.points(keep_invalid=True)[:, :2]
    r = np.where(scan.valid, scan.ranges, 0.0)  # no-returns are inf or NaN; never joined anyway
    joined = scan.valid[:-1] & scan.valid[1:] & (np.abs(np.diff(r)) < max_gap)
    fig, ax = plt.subplots(figsize=(6.4, 5.2), layout="constrained")
    # plot laser y (left) to the left: the horizontal axis is -y, the vertical is x (forward)
    xy = pts[:, ::-1] * (-1.0, 1.0)
    ok = scan.valid
    ax.scatter(xy[ok, 0], xy[ok, 1], s=5, color="0.2", linewidths=0, zorder=4,
               label="valid returns")
    segments = np.stack([xy[:-1][joined], xy[1:][joined]], axis=1)  # (S, 2, 2)
    ax.add_collection(LineCollection(segments, colors="tab:blue", linewidths=1.4, zorder=3))
    # the camera's horizontal field of view, drawn from the laser origin (the offset is cm)
    cam_in_laser = frame.laser_to_camera.inverse()
    half = np.arctan2(frame.camera.width / 2, frame.camera.fx)
    reach = float(np.nanmax(np.where(ok, scan.ranges, np.nan)))
    for side in (-1, 1):
        d = cam_in_laser.apply_direction(np.array([side * np.tan(half), 0.0, 1.0]))
        d = d[:2] / np.linalg.norm(d[:2]) * reach
        ax.plot([0, -d[1]], [0, d[0]], color="tab:orange", ls="--", lw=1, zorder=4)
    ax.plot([], [], color="tab:blue", label=f"segments joined (|Δr| < {max_gap} m)")
    ax.plot([], [], color="tab:orange", ls="--", label="camera field of view")
    ax.scatter([0], [0], marker="^", s=60, color="tab:red", zorder=4, label="laser origin")
    ax.set_aspect("equal")
    ax.set_xlabel("laser -y: to the right [m]")
    ax.set_ylabel("laser x: forward [m]")
    ax.set_title("the scan from above, laser frame: 270°, 0.25° steps", fontsize=9)
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)
    fig.savefig(out, dpi=110, metadata=PNG_META)
    plt.close(fig)


def dropout_figure(frame: Frame, out: Path) -> None:
    """proj-d and ref-d as the scan thins: random beam dropout and a 1.0° sensor."""
    cases: list[tuple[str, LaserScan]] = [
        ("0.25°", frame.scan),
        ("keep 25 %", random_beam_dropout(frame.scan, keep_ratio=0.25, seed=0)),
        ("1.0°", decimate_scan(frame.scan, np.deg2rad(1.0))),
    ]
    vmax = float(np.percentile(frame.depth[frame.depth > 0], 98))
    fig, axes = plt.subplots(2, 3, figsize=(9.6, 4.8), layout="constrained")
    for col, (name, scan) in enumerate(cases):
        proj = projected_depth(scan, frame.camera, frame.laser_to_camera)
        ref = reference_depth(scan, frame.camera, frame.laser_to_camera, gravity=frame.gravity)
        _depth_panel(axes[0, col], proj, f"proj-d, {name}: {np.count_nonzero(proj)} px", vmax, dots=True)
        im = _depth_panel(axes[1, col], ref, f"ref-d, {name}: {100 * np.mean(ref > 0):.0f} %", vmax)
    fig.colorbar(im, ax=axes, shrink=0.7, label=f"depth [m] ({CMAP})")
    fig.suptitle("full scan (0.25° steps) | random beam dropout, keep ratio 0.25 | "
                 "decimated to 1.0° (an LDS-01-like sensor)", fontsize=9)
    fig.savefig(out, dpi=100, metadata=PNG_META)
    plt.close(fig)


#: The rig file's example (docs/rig-file.md): the camera 12 cm above and 3 cm behind the laser.
EXAMPLE_LASER_TO_CAMERA = np.array(
    [[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.12], [1.0, 0.0, 0.0, 0.03], [0.0, 0.0, 0.0, 1.0]])


def _axes_2d(ax: Axes, origin: np.ndarray, rotation: np.ndarray, plane: np.ndarray, color: str,
             length: float = 0.05) -> None:
    """Draw a frame's axes in a 2D view.

    ``rotation``'s columns are the frame's x, y, z in laser coordinates; ``plane`` (2, 3) maps
    laser coordinates to the view's (right, up). An axis along the viewing direction is drawn
    as a dot (towards the viewer) or a cross (away), as in physics drawings.
    """
    o = plane @ origin
    normal = np.cross(np.append(plane[0], 0)[:3], np.append(plane[1], 0)[:3])  # towards the viewer
    for k, name in enumerate("xyz"):
        axis = rotation[:, k]
        d = plane @ axis
        if np.linalg.norm(d) < 1e-9:
            toward = float(axis @ normal) > 0
            ax.scatter(*o, s=110, facecolors="white", edgecolors=color, zorder=5)
            ax.scatter(*o, s=14 if toward else 40, marker="o" if toward else "x", color=color,
                       zorder=6)
            ax.annotate(f"{name} ({'out of' if toward else 'into'} page)", o, xytext=(8, -14),
                        textcoords="offset points", color=color, fontsize=8)
            continue
        ax.annotate("", xy=o + length * d, xytext=o,
                    arrowprops={"arrowstyle": "-|>", "color": color, "lw": 1.6})
        ax.annotate(name, o + 1.2 * length * d, color=color, fontsize=10, ha="center", va="center")


def rig_figure(out: Path) -> None:
    """The rig's two frames, side and top views, and the image's pixel convention."""
    laser_to_camera = RigidTransform.from_matrix(EXAMPLE_LASER_TO_CAMERA)
    camera_to_laser = laser_to_camera.inverse()  # drawn in the laser frame, which is level
    cam_origin = camera_to_laser.apply(np.zeros((1, 3)))[0]  # (-0.03, 0, 0.12)
    cam_axes = camera_to_laser.rotation
    laser_axes = np.eye(3)
    fig, axes = plt.subplots(1, 3, figsize=(12.0, 4.4), layout="constrained",
                             gridspec_kw={"width_ratios": [1.0, 1.0, 1.1]})
    views = {
        "side view, from the robot's right":
            np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
        "top view, from above":
            np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0]]),
    }
    for ax, (title, plane) in zip(axes[:2], views.items(), strict=True):
        _axes_2d(ax, np.zeros(3), laser_axes, plane, "tab:red")
        _axes_2d(ax, cam_origin, cam_axes, plane, "tab:blue")
        c = plane @ cam_origin
        ax.plot([c[0], 0], [c[1], 0], color="gray", ls=":", lw=1.2)
        ax.annotate("laser", (0, 0), xytext=(6, 6), textcoords="offset points",
                    color="tab:red", fontsize=9, fontweight="bold")
        ax.annotate("camera", c, xytext=(-50, 6), textcoords="offset points", color="tab:blue",
                    fontsize=9, fontweight="bold")
        ax.set_title(title, fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(-0.13, 0.14)
        ax.set_ylim(-0.1, 0.18)
        ax.set_xticks([-0.1, 0.0, 0.1])
        ax.set_yticks([-0.1, 0.0, 0.1])
        ax.grid(alpha=0.25)
    side, top = axes[0], axes[1]
    side.plot([0, 0.14], [0, 0], color="tab:red", alpha=0.35, lw=3, solid_capstyle="butt")
    side.annotate("scan plane (laser z = 0)", (0.05, -0.025), color="tab:red", fontsize=8)
    side.annotate("", xy=(0.11, 0.03), xytext=(0.11, 0.13),
                  arrowprops={"arrowstyle": "-|>", "color": "black"})
    side.annotate("gravity: (0, 0, -1)\nin the laser frame", (0.075, 0.14), fontsize=8)
    side.annotate("t = (0, 0.12, 0.03) m:\nthe laser origin in\ncamera coordinates",
                  xy=(-0.012, 0.05), xytext=(-0.125, -0.085), fontsize=8, color="gray",
                  arrowprops={"arrowstyle": "->", "color": "gray"})
    side.set_xlabel("laser x [m]")
    side.set_ylabel("laser z [m]")
    angles = np.deg2rad(np.linspace(-135, 135, 37))
    fan = 0.12 * np.stack([-np.sin(angles), np.cos(angles)], axis=1)
    for q in fan:
        top.plot([0, q[0]], [0, q[1]], color="tab:red", alpha=0.25, lw=0.8)
    top.annotate("beams: angle_min + i·increment,\ncounter-clockwise about +z", (-0.125, -0.09),
                 fontsize=8, color="tab:red")
    top.set_xlabel("laser -y [m]")
    top.set_ylabel("laser x [m]")

    # the image plane: pixel centres at integers, v down
    ax = axes[2]
    w, h, cx, cy = 8, 6, 3.5, 2.5
    grid = np.indices((h, w))
    ax.imshow((grid[0] + grid[1]) % 2, cmap="Greys", vmin=0, vmax=6,
              extent=(-0.5, w - 0.5, h - 0.5, -0.5))
    ax.scatter(grid[1].ravel(), grid[0].ravel(), s=6, color="tab:blue")
    ax.annotate("", xy=(w - 0.5, -0.9), xytext=(-0.5, -0.9), arrowprops={"arrowstyle": "-|>"},
                annotation_clip=False)
    ax.text(w / 2 - 0.5, -1.15, "u: camera x, right [px]", ha="center", fontsize=9)
    ax.annotate("", xy=(-0.9, h - 0.5), xytext=(-0.9, -0.5), arrowprops={"arrowstyle": "-|>"},
                annotation_clip=False)
    ax.text(-1.15, h / 2 - 0.5, "v: camera y, down [px]", rotation=90, va="center", ha="right",
            fontsize=9)
    ax.scatter([cx], [cy], marker="+", s=120, color="tab:orange", zorder=3)
    ax.text(cx + 0.15, cy - 0.2, "(cx, cy)", color="tab:orange", fontsize=9)
    ax.text(0, 0.4, "(0, 0)", fontsize=8, ha="center", va="top")
    ax.text(w - 1, h - 1 + 0.4, "(W-1, H-1)", fontsize=8, ha="center", va="top")
    ax.set_xlim(-1.7, w)
    ax.set_ylim(h + 0.2, -1.7)
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.set_title("image: integer (u, v) are pixel centres;\n"
                 "it spans [-0.5, W-0.5] x [-0.5, H-0.5]", fontsize=9)
    fig.savefig(out, dpi=110, metadata=PNG_META)
    plt.close(fig)


#: file name -> what draws it (a frame of the synthetic store, or nothing)
FIGURES = {
    "input-methods.png": input_methods_figure,
    "scan-topdown.png": scan_topdown_figure,
    "dropout.png": dropout_figure,
}
RIG_FIGURE = "rig-frames.png"


def generate(out_dir: Path) -> list[Path]:
    """Write every figure into ``out_dir``; returns the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        frame = synthetic_frame(Path(tmp))
    written = []
    for name, draw in FIGURES.items():
        draw(frame, out_dir / name)
        written.append(out_dir / name)
    rig_figure(out_dir / RIG_FIGURE)
    written.append(out_dir / RIG_FIGURE)
    return written


def learning_curves(source: Path, out_dir: Path) -> list[Path]:
    """Every ``*-curves.png`` of ``source`` redrawn from the ``*-curves.json`` beside it."""
    from msdpn_bench.report.curves import plot_curves, read_curves

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for found in sorted(source.glob("*-curves.json")):
        points, title = read_curves(found)
        plot_curves(points, out_dir / found.with_suffix(".png").name, title)
        written.append(out_dir / found.with_suffix(".png").name)
    return written


def quick_comparison(out: Path, runs: Path) -> Path:
    """``msdpn-bench compare --dataset synthetic --preset quick --out RUNS`` (the main job: its
    cached runs are reused), its ``comparison.png`` copied to ``out``."""
    from msdpn_bench.cli import main as bench

    bench(["compare", "--dataset", "synthetic", "--preset", "quick", "--out", str(runs), "--no-progress"],
          standalone_mode=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(runs / "comparison.png", out)
    return out


def results(out_dir: Path, runs: Path) -> list[Path]:
    """docs/results/'s pictures into ``out_dir``: the learning curves, then the main job's comparison."""
    written = learning_curves(RESULTS / "learning-curves", out_dir / "learning-curves")
    return [*written, quick_comparison(out_dir / "quick-comparison.png", runs)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=IMG, help="output folder (default: docs/img)")
    parser.add_argument("--results", action="store_true",
                        help="also docs/results/: the learning curves, and the main job's comparison (trains it)")
    parser.add_argument("--runs", type=Path, default=MAIN_JOB,
                        help="the main job's output folder, whose runs --results reuses (default: results/quick)")
    args = parser.parse_args(argv)
    for path in generate(args.out):
        print(path)
    for path in results(RESULTS, args.runs) if args.results else ():
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
