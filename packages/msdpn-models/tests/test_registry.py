"""The registry: public API, validation of registrations and configs, errors, light imports."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import msdpn_models
import pluggy
import pytest
import torch
from msdpn_models import ModelCard, hookimpl
from msdpn_models.hookspecs import HOOK_VERSION
from msdpn_models.registry import (
    DuplicateModelError,
    ModelConfigError,
    ModelRegistry,
    PluginSource,
    RegistrationError,
    UnknownModelError,
)
from torch import nn

BUILTIN = ["cheng-cspn", "liao", "ma-karaman", "msdpn"]
SOURCE_A = PluginSource("a = plugin_a", "plugin-a", "1.0")
SOURCE_B = PluginSource("b = plugin_b", "plugin-b", "2.0")


class Tiny(nn.Module):
    """Placeholder model (tests only): records the config its builder got."""

    def __init__(self, input_method: str, width: int) -> None:
        super().__init__()
        self.input_method, self.width = input_method, width
        self.conv = nn.Conv2d(3 if input_method == "rgb" else 4, 1, 3, padding=1)


def build_tiny(input_method: str = "proj-d", width: int = 4) -> nn.Module:
    return Tiny(input_method, width)


def card(name: str, **fields) -> ModelCard:
    return ModelCard(name=name, paper="test", summary="a placeholder", **fields)


class Plugin:
    """A plugin object whose hook adds the given (name, builder, card) triples."""

    def __init__(self, *models, swallow: bool = False) -> None:
        self.models, self.swallow, self.registrar = models, swallow, None

    @hookimpl
    def msdpn_register_models(self, registry) -> None:
        self.registrar = registry
        for model in self.models:
            try:
                registry.add(*model)
            except RegistrationError:
                if not self.swallow:
                    raise


def registry_with(*models) -> ModelRegistry:
    registry = ModelRegistry()
    registry.register_plugin(Plugin(*models), SOURCE_A)
    return registry


# --- the shared registry and the built-in plugin --------------------------------------------


def test_builtin_models_come_through_the_builtin_entry_point():
    msdpn_models.reload_plugins()
    report = msdpn_models.plugin_report()
    builtin = report.plugins[0]
    assert (builtin.distribution, builtin.entry_point) == ("msdpn-models",
                                                           "builtin = msdpn_models.builtin")
    assert builtin.version == msdpn_models.__version__
    assert list(builtin.models) == BUILTIN
    names = msdpn_models.list_models()
    assert names == sorted(names) and set(BUILTIN) <= set(names)


def test_every_listed_model_has_its_card():
    for name in msdpn_models.list_models():
        got = msdpn_models.get_card(name)
        assert isinstance(got, ModelCard) and got.name == name


def test_create_builtin_model_passes_config_through():
    model = msdpn_models.create_model("msdpn", input_method="rgb", stages=1)
    assert isinstance(model, nn.Module) and model.input_method == "rgb"
    out = model.eval()(torch.rand(1, 3, 33, 47))
    assert out.shape == (1, 1, 33, 47)
    with pytest.raises(ValueError, match="msdpn"):
        msdpn_models.create_model("msdpn", stages=1, no_such_option=3)


@pytest.mark.parametrize("call", [msdpn_models.create_model, msdpn_models.get_card])
def test_unknown_name_lists_close_matches(call):
    with pytest.raises(UnknownModelError) as info:
        call("msdnp")
    assert isinstance(info.value, KeyError)
    message = str(info.value)
    assert "\n" not in message and message.startswith("unknown model 'msdnp': did you mean msdpn")
    assert "known models: cheng-cspn, " in message


# --- registering: validation is all or nothing -----------------------------------------------


def test_registered_plugin_builds_with_card_defaults_and_config():
    registry = registry_with(("tiny", build_tiny, card("tiny", defaults={"input_method": "ref-d"})))
    assert registry.names() == ["tiny"]
    model = registry.create_model("tiny", width=7)
    assert (model.input_method, model.width) == ("ref-d", 7)
    assert registry.create_model("tiny", input_method="rgb").conv.in_channels == 3
    [info] = registry.report().plugins
    assert (info.distribution, info.version, info.models) == ("plugin-a", "1.0", ("tiny",))


def test_input_method_is_checked_against_the_card():
    registry = registry_with(("tiny", build_tiny, card("tiny", input_methods=("proj-d", "ref-d"))))
    assert registry.create_model("tiny").input_method == "proj-d"  # the card's first method
    with pytest.raises(ModelConfigError, match=r"'tiny' does not take input_method='rgb'; "
                                               r"it takes proj-d, ref-d"):
        registry.create_model("tiny", input_method="rgb")


def test_unknown_and_missing_config_keys_name_the_model_and_the_accepted_keys():
    def needs_size(input_method: str, size: int) -> nn.Module:
        return nn.Identity()

    registry = registry_with(("tiny", build_tiny, card("tiny")),
                             ("sized", needs_size, card("sized")))
    with pytest.raises(ModelConfigError) as info:
        registry.create_model("tiny", widht=3)
    assert str(info.value) == ("model 'tiny' got unknown config key(s) widht (did you mean "
                               "width?); accepted keys: input_method, width")
    with pytest.raises(ModelConfigError, match="model 'sized' needs config key.* size"):
        registry.create_model("sized")
    assert isinstance(registry.create_model("sized", size=2), nn.Identity)


def test_builder_with_kwargs_takes_any_key():
    def open_ended(**config) -> nn.Module:
        return Tiny(config["input_method"], config.get("width", 1))

    registry = registry_with(("open", open_ended, card("open")))
    assert registry.create_model("open", width=5, anything=1).width == 5


def test_builder_returning_a_non_module_is_an_error():
    registry = registry_with(("tiny", lambda input_method: "model", card("tiny")))
    with pytest.raises(RegistrationError, match="returned str, not a torch.nn.Module"):
        registry.create_model("tiny")


@pytest.mark.parametrize(
    ("model", "message"),
    [
        (("tiny", "build_tiny", card("tiny")), "builder of model 'tiny' is a str, not callable"),
        (("tiny", build_tiny, {"name": "tiny"}), "card of model 'tiny' is a dict, not a"),
        (("tiny", build_tiny, card("other")), "'tiny' is registered with the card of 'other'"),
        (("Tiny Net", build_tiny, card("Tiny Net")), "is not a lower-case name"),
        (("tiny", lambda width=1: None, card("tiny")), "does not accept the keyword.* input_method"),
        (("tiny", build_tiny, card("tiny", defaults={"depth": 2})), "does not accept.* depth"),
        (("tiny", build_tiny, card("tiny", channels={"rgb": 3})), "no channels for input method"),
        (("tiny", build_tiny, card("tiny", input_methods=())), "lists no input methods"),
        (("tiny", build_tiny, card("tiny", input_methods=("rgb",), defaults={"input_method": "ref-d"})),
         "default input_method 'ref-d' is not one of"),
    ],
)
@pytest.mark.parametrize("swallow", [False, True])
def test_bad_registration_drops_the_whole_plugin(model, message, swallow):
    registry = ModelRegistry()
    good = ("good", build_tiny, card("good"))
    with pytest.raises(RegistrationError, match=message):
        # swallow: the plugin catches the error, and is dropped all the same
        registry.register_plugin(Plugin(good, model, swallow=swallow), SOURCE_A)
    assert registry.names() == [] and registry.report().plugins == ()
    assert registry.plugin_manager.get_plugins() == set()


def test_duplicate_names_name_both_sources():
    registry = registry_with(("tiny", build_tiny, card("tiny")))
    plugin_b = Plugin(("other", build_tiny, card("other")), ("tiny", build_tiny, card("tiny")))
    with pytest.raises(DuplicateModelError) as info:
        registry.register_plugin(plugin_b, SOURCE_B)
    assert str(info.value) == (
        "model name 'tiny' from plugin-b 2.0 (entry point 'b = plugin_b') is already registered "
        "by plugin-a 1.0 (entry point 'a = plugin_a')"
    )
    assert registry.names() == ["tiny"] and registry.entry("tiny").source == SOURCE_A
    assert not registry.plugin_manager.is_registered(plugin_b)
    with pytest.raises(DuplicateModelError, match="'x' is registered twice by plugin-b"):
        registry.register_plugin(Plugin(*[("x", build_tiny, card("x"))] * 2), SOURCE_B)


def test_add_after_the_hook_returned_is_refused():
    plugin = Plugin()
    ModelRegistry().register_plugin(plugin, SOURCE_A)
    with pytest.raises(RegistrationError, match="after msdpn_register_models returned"):
        plugin.registrar.add("late", build_tiny, card("late"))


def test_hook_version_is_checked():
    class Future(Plugin):
        MSDPN_HOOK_VERSION = HOOK_VERSION + 1

    registry = ModelRegistry()
    with pytest.raises(RegistrationError, match=f"hook version {HOOK_VERSION + 1}.* speaks hook "
                                                f"version {HOOK_VERSION}"):
        registry.register_plugin(Future(("tiny", build_tiny, card("tiny"))), SOURCE_A)
    assert registry.names() == []


class WrongArgument:
    @hookimpl
    def msdpn_register_models(self, models) -> None:
        raise AssertionError("never called")


class UnknownHook(Plugin):
    @hookimpl
    def msdpn_register_datasets(self, registry) -> None:
        raise AssertionError("never called")


class NoHook:
    def msdpn_register_models(self, registry) -> None:  # not marked with hookimpl
        raise AssertionError("never called")


@pytest.mark.parametrize(
    ("plugin", "error", "message"),
    [
        (WrongArgument(), pluggy.PluginValidationError, "models"),
        (UnknownHook(("tiny", build_tiny, card("tiny"))), RegistrationError,
         "unknown hook.* msdpn_register_datasets"),
        (NoHook(), RegistrationError, "implements no msdpn_register_models"),
    ],
)
def test_bad_hooks_leave_the_plugin_manager_untouched(plugin, error, message):
    registry = ModelRegistry()
    with pytest.raises(error, match=message):
        registry.register_plugin(plugin, SOURCE_A)
    assert registry.names() == [] and registry.plugin_manager.get_plugins() == set()
    assert registry.plugin_manager.hook.msdpn_register_models.get_hookimpls() == []


def test_raising_hook_unregisters_the_plugin():
    class Raising(Plugin):
        @hookimpl
        def msdpn_register_models(self, registry) -> None:
            registry.add("half", build_tiny, card("half"))
            raise RuntimeError("boom")

    registry = ModelRegistry()
    with pytest.raises(RuntimeError, match="boom"):
        registry.register_plugin(Raising(), SOURCE_A)
    assert registry.names() == [] and registry.plugin_manager.get_plugins() == set()
    registry.register_plugin(Plugin(("half", build_tiny, card("half"))), SOURCE_B)
    assert registry.entry("half").source == SOURCE_B


# --- pip install msdpn-models stays light ------------------------------------------------------

_IMPORTS = """
import json, sys
# msdpn-core is a dependency, but only its numpy-free modules (inputs, errors) load at import
heavy = ["h5py", "zarr", "click", "numpy", "yaml", "msdpn_core.projection", "msdpn_data", "msdpn_bench"]
import msdpn_models
after_import = sorted(m for m in ["torch", "msdpn_models.builtin", *heavy] if m in sys.modules)
model = msdpn_models.create_model(msdpn_models.list_models()[0])
after_create = sorted(m for m in heavy if m in sys.modules and m != "numpy")  # torch brings numpy
print(json.dumps([after_import, after_create, "msdpn_models.builtin" in sys.modules]))
"""


def test_msdpn_models_imports_nothing_heavy_and_loads_plugins_lazily():
    env = {**os.environ, "MSDPN_DISABLE_PLUGINS": "1"}
    out = subprocess.run([sys.executable, "-c", _IMPORTS], capture_output=True, text=True,
                         env=env, check=True).stdout
    after_import, after_create, loaded = json.loads(out)
    assert after_import == []  # not even torch, and no plugin, until the first call
    assert after_create == []
    assert loaded
