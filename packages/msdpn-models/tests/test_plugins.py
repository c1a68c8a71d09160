"""Entry-point loading with real distributions: throwaway plugins installed in tmp_path."""

from __future__ import annotations

import importlib
import subprocess
import sys
import zipfile
from pathlib import Path

import msdpn_models
import pytest
from msdpn_models import PluginLoadError, PluginWarning
from msdpn_models.registry import DISABLE_ENV, STRICT_ENV, default_registry
from torch import nn

BUILTIN = ["cheng-cspn", "liao", "ma-karaman", "msdpn"]

# A plugin module: {adds} is the body of its hook, {top} runs at import.
PLUGIN = """
import torch
from msdpn_models import ModelCard, hookimpl
{top}

def build(input_method="proj-d", width=4):
    return torch.nn.Conv2d(3 if input_method == "rgb" else 4, 1, 3, padding=1)

def card(name):
    return ModelCard(name=name, paper="test", summary="a throwaway plugin")

@hookimpl
def msdpn_register_models(registry):
{adds}
"""


def plugin_code(*adds: str, top: str = "") -> str:
    body = "\n".join(f"    {line}" for line in adds) or "    pass"
    return PLUGIN.format(top=top, adds=body)


def add_model(name: str) -> str:
    return f"registry.add({name!r}, build, card({name!r}))"


class Site:
    """A directory on sys.path holding plugin modules and their .dist-info metadata."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.modules: list[str] = []

    def add(self, dist: str, code: str, *, entry: str = "plugin") -> str:
        module = dist.replace("-", "_")
        (self.root / f"{module}.py").write_text(code)
        info = self.root / f"{module}-0.1.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
        (info / "entry_points.txt").write_text(f"[msdpn.models]\n{entry} = {module}\n")
        self.modules.append(module)
        importlib.invalidate_caches()
        return module


@pytest.fixture
def site(tmp_path, monkeypatch):
    root = tmp_path / "site"
    root.mkdir()
    monkeypatch.syspath_prepend(str(root))
    monkeypatch.delenv(STRICT_ENV, raising=False)
    monkeypatch.delenv(DISABLE_ENV, raising=False)
    msdpn_models.reload_plugins()
    site = Site(root)
    yield site
    for module in site.modules:
        sys.modules.pop(module, None)
    msdpn_models.reload_plugins()  # lazy: the next use loads the restored environment


def only_failure(dist: str):
    [failure] = [f for f in msdpn_models.plugin_report().failures if f.distribution == dist]
    return failure


def assert_gone(module: str) -> None:
    """No model, plugin or hook implementation of ``module`` is left in the shared registry."""
    pm = default_registry().plugin_manager
    assert all(getattr(p, "__name__", "") != module for p in pm.get_plugins())
    impls = pm.hook.msdpn_register_models.get_hookimpls()
    assert all(getattr(i.plugin, "__name__", "") != module for i in impls)


def test_plugin_from_a_distribution_is_used_like_a_builtin(site):
    site.add("tmp-good-plugin", plugin_code(add_model("tmp-good")))
    names = msdpn_models.list_models()
    assert {"tmp-good", "example-unet", *BUILTIN} <= set(names)
    report = msdpn_models.plugin_report()
    [info] = [p for p in report.plugins if p.distribution == "tmp-good-plugin"]
    assert (info.version, info.entry_point, info.models) == ("0.1", "plugin = tmp_good_plugin",
                                                             ("tmp-good",))
    assert report.plugins[0].distribution == "msdpn-models" and report.failures == ()
    model = msdpn_models.create_model("tmp-good", input_method="rgb")
    assert isinstance(model, nn.Conv2d) and model.in_channels == 3


def build_wheel(directory: Path, dist: str, version: str, files: dict[str, str]) -> Path:
    """A pure-Python wheel (a zip with .dist-info), made by hand so no build backend is needed."""
    module = dist.replace("-", "_")
    info = f"{module}-{version}.dist-info"
    files = {
        **files,
        f"{info}/METADATA": f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n",
        f"{info}/WHEEL": "Wheel-Version: 1.0\nGenerator: msdpn-tests\nRoot-Is-Purelib: true\n"
                         "Tag: py3-none-any\n",
    }
    files[f"{info}/RECORD"] = "".join(f"{name},,\n" for name in [*files, f"{info}/RECORD"])
    wheel = directory / f"{module}-{version}-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w") as archive:
        for name, text in files.items():
            archive.writestr(name, text)
    return wheel


def test_plugin_installed_by_pip_into_a_target_dir(tmp_path, monkeypatch):
    wheel = build_wheel(tmp_path, "tmp-pip-plugin", "3.1", {
        "tmp_pip_plugin/__init__.py": plugin_code(add_model("tmp-pip")),
        "tmp_pip_plugin-3.1.dist-info/entry_points.txt": "[msdpn.models]\npipped = tmp_pip_plugin\n",
    })
    target = tmp_path / "target"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index",
                    "--target", str(target), str(wheel)], check=True)
    monkeypatch.syspath_prepend(str(target))
    monkeypatch.delenv(DISABLE_ENV, raising=False)
    msdpn_models.reload_plugins()
    try:
        assert msdpn_models.get_card("tmp-pip").name == "tmp-pip"
        [info] = [p for p in msdpn_models.plugin_report().plugins if p.distribution == "tmp-pip-plugin"]
        assert (info.version, info.entry_point, info.models) == ("3.1", "pipped = tmp_pip_plugin",
                                                                 ("tmp-pip",))
    finally:
        sys.modules.pop("tmp_pip_plugin", None)
        msdpn_models.reload_plugins()


def test_import_failure_is_skipped_with_a_warning_naming_the_distribution(site):
    site.add("tmp-broken-import", plugin_code(add_model("tmp-never"),
                                              top="import msdpn_no_such_dependency"))
    site.add("tmp-fine", plugin_code(add_model("tmp-fine")))
    with pytest.warns(PluginWarning, match=r"skipped model plugin tmp-broken-import 0.1 \(entry "
                                           r"point 'plugin = tmp_broken_import'\): "
                                           r"ModuleNotFoundError: No module named"):
        names = msdpn_models.list_models()
    assert "tmp-never" not in names and {"tmp-fine", *BUILTIN} <= set(names)
    failure = only_failure("tmp-broken-import")
    assert failure.error.startswith("ModuleNotFoundError: No module named 'msdpn_no_such_dependency'")
    assert failure.version == "0.1" and failure.entry_point == "plugin = tmp_broken_import"
    with pytest.raises(KeyError, match="1 plugin.* failed to load"):
        msdpn_models.create_model("tmp-never")


def test_raising_hook_leaves_none_of_its_models(site):
    module = site.add("tmp-raising", plugin_code(add_model("tmp-half"),
                                                 "raise RuntimeError('boom')"))
    with pytest.warns(PluginWarning, match="tmp-raising 0.1 .*RuntimeError: boom"):
        names = msdpn_models.list_models()
    assert "tmp-half" not in names
    assert_gone(module)


@pytest.mark.parametrize(
    ("adds", "error"),
    [
        (["registry.add('tmp-bad', 'build', card('tmp-bad'))"], "not callable"),
        (["registry.add('tmp-bad', build, {'name': 'tmp-bad'})"], "not a msdpn_models.ModelCard"),
        (["registry.add('tmp-bad', build, card('tmp-other'))"], "registered with the card of"),
    ],
)
def test_bad_registration_skips_the_plugin(site, adds, error):
    module = site.add("tmp-bad-model", plugin_code(add_model("tmp-ok"), *adds))
    with pytest.warns(PluginWarning, match=f"tmp-bad-model 0.1 .*RegistrationError: .*{error}"):
        names = msdpn_models.list_models()
    assert "tmp-ok" not in names and "tmp-bad" not in names
    assert_gone(module)


def test_bad_hook_signature_skips_the_plugin(site):
    code = plugin_code(add_model("tmp-sig")).replace("msdpn_register_models(registry)",
                                                    "msdpn_register_models(reg)")
    module = site.add("tmp-bad-hook", code)
    with pytest.warns(PluginWarning, match="tmp-bad-hook 0.1 .*PluginValidationError"):
        assert "tmp-sig" not in msdpn_models.list_models()
    assert_gone(module)


def test_duplicate_of_a_builtin_names_both_distributions(site):
    module = site.add("tmp-dup-plugin", plugin_code(add_model("tmp-dup-other"), add_model("msdpn")))
    with pytest.warns(PluginWarning) as record:
        names = msdpn_models.list_models()
    [message] = [str(w.message) for w in record if "tmp-dup-plugin" in str(w.message)]
    assert "DuplicateModelError: model name 'msdpn' from tmp-dup-plugin 0.1" in message
    assert "already registered by msdpn-models 0.1.0 (entry point 'builtin = " in message
    assert "tmp-dup-other" not in names
    assert default_registry().entry("msdpn").source.distribution == "msdpn-models"
    assert_gone(module)


def test_strict_mode_raises(site, monkeypatch):
    site.add("tmp-strict-broken", plugin_code(top="raise ImportError('cannot import it')"))
    monkeypatch.setenv(STRICT_ENV, "1")
    msdpn_models.reload_plugins()
    with pytest.raises(PluginLoadError, match="tmp-strict-broken 0.1 .*ImportError: cannot "
                                              "import it .*strict mode") as info:
        msdpn_models.list_models()
    assert isinstance(info.value.__cause__, ImportError)
    with pytest.raises(PluginLoadError):  # nothing half-loaded was cached
        msdpn_models.create_model("msdpn")
    monkeypatch.setenv(STRICT_ENV, "0")
    msdpn_models.reload_plugins()
    with pytest.warns(PluginWarning, match="tmp-strict-broken"):
        assert set(BUILTIN) <= set(msdpn_models.list_models())
    assert not msdpn_models.plugin_report().strict


def test_disabled_plugins_load_only_the_builtin(site, monkeypatch):
    site.add("tmp-disabled-good", plugin_code(add_model("tmp-disabled")))
    site.add("tmp-disabled-broken", plugin_code(top="import msdpn_no_such_dependency"))
    monkeypatch.setenv(DISABLE_ENV, "1")
    msdpn_models.reload_plugins()
    assert msdpn_models.list_models() == BUILTIN  # no example-unet either
    report = msdpn_models.plugin_report()
    assert report.third_party_disabled and report.failures == ()
    assert [p.distribution for p in report.plugins] == ["msdpn-models"]


def test_loading_is_cached_until_reload(site):
    before = msdpn_models.list_models()
    site.add("tmp-late", plugin_code(add_model("tmp-late")))
    assert msdpn_models.list_models() == before
    msdpn_models.reload_plugins()
    assert "tmp-late" in msdpn_models.list_models()


@pytest.mark.parametrize(("top", "adds"), [("raise SystemExit(3)", ()), ("", ("raise SystemExit(3)",)),
                                           ("", ("raise GeneratorExit('odd')",))])
def test_a_plugin_that_exits_is_skipped_not_the_host(site, top, adds):
    module = site.add("tmp-exiting", plugin_code(add_model("tmp-exit"), *adds, top=top))
    error = "GeneratorExit: odd" if "GeneratorExit" in str(adds) else "SystemExit: 3"
    with pytest.warns(PluginWarning, match=f"skipped model plugin tmp-exiting 0.1 .*{error}"):
        names = msdpn_models.list_models()
    assert "tmp-exit" not in names and set(BUILTIN) <= set(names)
    assert only_failure("tmp-exiting").error == error
    assert_gone(module)


def test_keyboard_interrupt_in_a_plugin_stops_the_load(site):
    site.add("tmp-interrupted", plugin_code(top="raise KeyboardInterrupt"))
    with pytest.raises(KeyboardInterrupt):
        msdpn_models.list_models()


def test_a_builder_that_exits_is_a_registration_error(site):
    site.add("tmp-exit-build", plugin_code(add_model("tmp-exit-build")).replace(
        'def build(input_method="proj-d", width=4):\n', 'def build(input_method="proj-d", width=4):\n'
                                                       '    raise SystemExit(4)\n'))
    with pytest.raises(msdpn_models.RegistrationError, match=r"builder of model 'tmp-exit-build' from "
                                                             r"tmp-exit-build 0.1 .*raised SystemExit: 4"):
        msdpn_models.create_model("tmp-exit-build")
