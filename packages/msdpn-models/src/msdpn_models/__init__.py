"""msdpn-models: MSDPN and its baselines behind a pluggy model registry.

::

    import msdpn_models
    msdpn_models.list_models()                       # ["cheng-cspn", "liao", "ma-karaman", ...]
    model = msdpn_models.create_model("msdpn", input_method="ref-d")
    depth = model(rgb, ref_d)                        # (B, 3, H, W) in [0, 1], (B, 1, H, W) m

Importing this package loads no plugin and no torch: plugins load on the first call.
"""

from msdpn_models.cards import INPUT_METHODS, InputSizes, ModelCard
from msdpn_models.hookspecs import HOOK_VERSION, hookimpl
from msdpn_models.registry import (
    DuplicateModelError,
    ModelConfigError,
    PluginFailure,
    PluginInfo,
    PluginLoadError,
    PluginReport,
    PluginWarning,
    RegistrationError,
    RegistryError,
    UnknownModelError,
    card_of,
    create_model,
    get_card,
    list_models,
    plugin_report,
    reload_plugins,
)

__version__ = "0.1.0"

__all__ = [
    "HOOK_VERSION",
    "INPUT_METHODS",
    "DuplicateModelError",
    "InputSizes",
    "ModelCard",
    "ModelConfigError",
    "PluginFailure",
    "PluginInfo",
    "PluginLoadError",
    "PluginReport",
    "PluginWarning",
    "RegistrationError",
    "RegistryError",
    "UnknownModelError",
    "card_of",
    "create_model",
    "get_card",
    "hookimpl",
    "list_models",
    "plugin_report",
    "reload_plugins",
]
