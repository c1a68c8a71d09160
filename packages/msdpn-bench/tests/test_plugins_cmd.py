"""msdpn-bench plugins: real distributions on sys.path (a working one and a broken one) are
listed with their versions and models, or with their error."""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import msdpn_models
import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_models.registry import DISABLE_ENV, STRICT_ENV

GOOD = """
import torch
from msdpn_models import ModelCard, hookimpl

def build(input_method="proj-d"):
    return torch.nn.Conv2d(3 if input_method == "rgb" else 4, 1, 3, padding=1)

@hookimpl
def msdpn_register_models(registry):
    registry.add("tiny-conv", build, ModelCard(name="tiny-conv", paper="none", summary="one conv",
                                               backbone="Conv-1"))
"""
BROKEN = "raise ImportError('this plugin needs libfoo')\n"


def _install(root: Path, dist: str, version: str, code: str) -> str:
    module = dist.replace("-", "_")
    (root / f"{module}.py").write_text(code)
    info = root / f"{module}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")
    (info / "entry_points.txt").write_text(f"[msdpn.models]\n{module.removeprefix('msdpn_')} = {module}\n")
    return module


@pytest.fixture
def site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):  # type: ignore[no-untyped-def]
    root = tmp_path / "site"
    root.mkdir()
    modules = [_install(root, "msdpn-good-plugin", "0.3.1", GOOD),
               _install(root, "msdpn-broken-plugin", "2.0", BROKEN)]
    monkeypatch.syspath_prepend(str(root))
    monkeypatch.delenv(STRICT_ENV, raising=False)
    monkeypatch.delenv(DISABLE_ENV, raising=False)
    importlib.invalidate_caches()
    msdpn_models.reload_plugins()
    yield root
    for module in modules:
        sys.modules.pop(module, None)
    msdpn_models.reload_plugins()


def test_lists_plugins_versions_models_and_failures(site: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(main, ["plugins"])
    assert res.exit_code == 0, res.output
    text = res.stdout
    assert "msdpn-models 0.1.0" in text and "msdpn-good-plugin 0.3.1" in text
    assert "tiny-conv" in text and "Conv-1" in text and "msdpn  " in text and "example-unet" in text
    failed = text[text.index("failed to load:"):]
    assert "msdpn-broken-plugin 2.0" in failed and "ImportError: this plugin needs libfoo" in failed

    res = runner.invoke(main, ["plugins", "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    by_dist = {p["distribution"]: p for p in data["plugins"]}
    assert by_dist["msdpn-good-plugin"]["version"] == "0.3.1"
    assert by_dist["msdpn-good-plugin"]["models"] == ["tiny-conv"]
    assert set(by_dist["msdpn-models"]["models"]) == {"cheng-cspn", "liao", "ma-karaman", "msdpn"}
    assert data["failures"] == [{"distribution": "msdpn-broken-plugin", "version": "2.0",
                                 "entry_point": "broken_plugin = msdpn_broken_plugin",
                                 "error": "ImportError: this plugin needs libfoo"}]


def test_strict_mode_is_a_one_line_error(site: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(STRICT_ENV, "1")
    msdpn_models.reload_plugins()
    res = CliRunner().invoke(main, ["plugins"])
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "msdpn-broken-plugin" in lines[0]
    assert "Traceback" not in res.output


def test_disabled_third_party_plugins_are_said(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(DISABLE_ENV, "1")
    msdpn_models.reload_plugins()
    try:
        res = CliRunner().invoke(main, ["plugins"])
    finally:
        monkeypatch.delenv(DISABLE_ENV)
        msdpn_models.reload_plugins()
    assert res.exit_code == 0 and "example-unet" not in res.stdout and DISABLE_ENV in res.stdout


def test_a_plugin_that_exits_on_import_is_listed_as_failed(site: Path) -> None:
    """A real entry-point plugin calling ``sys.exit(3)`` at import: the command still lists the
    others and exits 0, counting it among the failures (it used to exit 3, listing nothing)."""
    _install(site, "msdpn-exiting-plugin", "1.0", "import sys\nsys.exit(3)\n")
    importlib.invalidate_caches()
    msdpn_models.reload_plugins()
    try:
        res = CliRunner().invoke(main, ["plugins", "--json"])
    finally:
        sys.modules.pop("msdpn_exiting_plugin", None)
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert "msdpn-good-plugin" in {p["distribution"] for p in data["plugins"]}
    failures = {f["distribution"]: f["error"] for f in data["failures"]}
    assert failures == {"msdpn-broken-plugin": "ImportError: this plugin needs libfoo",
                        "msdpn-exiting-plugin": "SystemExit: 3"}
