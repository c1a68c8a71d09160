"""A real ``roscore`` on a free loopback port, and the node and the client as processes of it.

The ROS environment (``ROS_MASTER_URI`` and the rest) is handed to the child processes only:
the test process's own environment is left as it was. Each process is stopped by its id.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import xmlrpc.client
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path

#: Seconds a roscore may take to answer.
START_TIMEOUT = 30.0


def ros_unavailable() -> str | None:
    """Why a real roscore and the node cannot run here (ROS 1 not installed), or ``None``."""
    from msdpn_ros.system import APT_INSTALL, missing_ros

    why = missing_ros()
    if why is None and shutil.which("roscore") is None:
        why = f"no roscore on PATH: {APT_INSTALL}"
    return why


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def ros_env(port: int, home: Path) -> dict[str, str]:
    """The environment of a process of the roscore on ``port``: loopback only, logs under ``home``.

    Args:
        port: the master's port.
        home: a folder for ROS_HOME and the logs.
    """
    env = {k: v for k, v in os.environ.items() if not k.startswith("ROS_")}
    return env | {"ROS_MASTER_URI": f"http://127.0.0.1:{port}/", "ROS_IP": "127.0.0.1",
                  "ROS_HOME": str(home), "ROS_LOG_DIR": str(home / "log")}


def _master_up(uri: str) -> bool:
    try:
        code, _, _ = xmlrpc.client.ServerProxy(uri).getSystemState("/msdpn_ros_test")
    except OSError:
        return False
    return code == 1


def _stop(proc: subprocess.Popen, timeout: float) -> None:
    """SIGINT (what Ctrl-C sends: ROS tools shut down cleanly on it), then SIGKILL of the
    process group the child leads."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@contextmanager
def roscore(home: Path) -> Iterator[dict[str, str]]:
    """Run ``roscore`` on a free port of 127.0.0.1; yields the environment of its processes.

    Args:
        home: a folder for its logs.
    """
    home.mkdir(parents=True, exist_ok=True)
    port = free_port()
    env = ros_env(port, home)
    with open(home / "roscore.log", "wb") as log:
        proc = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            deadline = time.monotonic() + START_TIMEOUT
            while not _master_up(env["ROS_MASTER_URI"]):
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"roscore on port {port} did not start: "
                                       f"{(home / 'roscore.log').read_text()[-2000:]}")
                time.sleep(0.2)
            yield env
        finally:
            _stop(proc, 15.0)


@contextmanager
def _process(command: list[str], env: dict[str, str], log: Path, timeout: float) -> Iterator[subprocess.Popen]:
    """Run ``command`` in ``env``, its output to ``log``; stopped on leaving (SIGINT, as Ctrl-C)."""
    with open(log, "wb") as out:
        proc = subprocess.Popen(command, env=env, stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            yield proc
        finally:
            _stop(proc, timeout)


def node(env: dict[str, str], args: list[str], log: Path) -> AbstractContextManager[subprocess.Popen]:
    """Run ``msdpn-ros ARGS`` (the venv's console script) in ``env`` while in the block; its
    stdout and stderr go to ``log``.

    Args:
        env: the roscore's environment.
        args: the command line after ``msdpn-ros``.
        log: where its output goes.
    """
    return _process([str(Path(sys.executable).with_name("msdpn-ros")), *args], env, log, 30.0)


def running_client(env: dict[str, str], args: list[str], log: Path) -> AbstractContextManager[subprocess.Popen]:
    """Run :mod:`msdpn_test_helpers.ros.client` with ``args`` in ``env`` while in the block.

    Args:
        env: the roscore's environment.
        args: its command line.
        log: where its output goes.
    """
    return _process([sys.executable, "-m", "msdpn_test_helpers.ros.client", *args], env, log, 10.0)


def client(env: dict[str, str], args: list[str], timeout: float) -> subprocess.CompletedProcess:
    """Run :mod:`msdpn_test_helpers.ros.client` with ``args`` in ``env`` to the end.

    Args:
        env: the roscore's environment.
        args: its command line.
        timeout: seconds it may take.
    """
    return subprocess.run([sys.executable, "-m", "msdpn_test_helpers.ros.client", *args], env=env,
                          capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
