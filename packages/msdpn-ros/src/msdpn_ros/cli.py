"""``msdpn-ros``: the node's command line (docs/ros-node.md).

Every flag is also a private ROS parameter (``--rig FILE`` or ``_rig:=FILE``); arguments with
``:=`` (parameters and remappings) go to rospy. A configuration error (a rig file that does
not parse, an unreadable checkpoint, a topic of the wrong type, a model that cannot run on the
device) is printed as one line ``error: ...`` with exit code 1, as ``msdpn-data`` and
``msdpn-bench`` print theirs; a bad message is skipped (:mod:`msdpn_ros.health`).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click
from msdpn_bench.cli.options import output_size_option
from msdpn_data.cli.group import USER_ERRORS, error_line
from msdpn_data.cli.options import topic_options

from msdpn_ros.settings import DEFAULT_SLOP, NodeError

_FILE = click.Path(dir_okay=False, path_type=Path)


@click.command("msdpn-ros")
@click.option("--checkpoint", type=_FILE, default=None, help="A checkpoint written by msdpn-bench train.")
@click.option("--onnx", type=_FILE, default=None, help="Or a model written by msdpn-bench export --format onnx.")
@click.option("--rig", type=_FILE, default=None,
              help="A rig file (docs/rig-file.md); without it K comes from CameraInfo and the "
                   "laser-to-camera transform from /tf_static.")
@topic_options(default=None)
@click.option("--slop", type=float, default=None,
              help=f"Seconds: the largest stamp difference of an image and its scan (default {DEFAULT_SLOP}).")
@click.option("--device", default=None, help="Where the model runs: cpu (the default), cuda or auto.")
@click.option("--precision", default=None,
              help="auto (the default: the fastest that agrees with fp32, timed on the first frames), fp32, "
                   "bf16 (where the CPU has AVX512_BF16 or AMX) or int8 (an --onnx file of export --quantize int8).")
@click.option("--preview/--no-preview", default=None, help="Also publish ~preview (CompressedImage).")
@click.option("--base-frame", default=None,
              help="The tf frame whose -z is down, for ref-d's gravity (default base_link).")
@click.option("--max-failures", type=click.IntRange(min=1), default=None, metavar="N",
              help="Stop after N frames in a row fail (default: never; a bad message is skipped).")
@output_size_option
def command(**flags: Any) -> None:
    """Publish MSDPN depth (~depth, ~camera_info, ~preview) from a camera and a 2D laser.

    Every flag is also a private ROS parameter (--rig FILE or _rig:=FILE; a flag wins), and
    NAME:=VALUE arguments go to rospy (remappings, __name:=NODE). Docs: docs/ros-node.md.
    """
    from msdpn_ros.system import add_debian_fallback, missing_ros

    add_debian_fallback()
    why = missing_ros()
    if why is not None:
        raise NodeError(why)
    from msdpn_ros.startup import start

    settings = start(flags, click.get_current_context().obj)  # refused here before torch is imported
    from msdpn_ros import node

    failure = node.run(settings)
    if failure is not None:
        raise failure


def main(argv: list[str] | None = None) -> None:
    """The ``msdpn-ros`` console script.

    Args:
        argv: the arguments (default: ``sys.argv[1:]``); ``NAME:=VALUE`` ones are rospy's.
    """
    args = sys.argv[1:] if argv is None else argv
    try:
        command.main([a for a in args if ":=" not in a], prog_name="msdpn-ros", standalone_mode=False,
                     obj=["msdpn-ros", *args])
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.Abort:
        sys.exit(130)
    except USER_ERRORS as exc:
        click.echo(error_line(exc), err=True)
        sys.exit(1)
