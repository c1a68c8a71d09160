"""The built-in plugin: registers the paper's four architectures through the public hook.

It is found like any third-party plugin, by its entry point in msdpn-models' own metadata
(``[project.entry-points."msdpn.models"] builtin = "msdpn_models.builtin"``), so the built-in
models go through exactly the checks a plugin's models go through.
"""

from __future__ import annotations

from msdpn_models.hookspecs import HOOK_VERSION, ModelRegistrar, hookimpl

MSDPN_HOOK_VERSION = HOOK_VERSION


@hookimpl
def msdpn_register_models(registry: ModelRegistrar) -> None:
    """Add ``msdpn``, ``ma-karaman``, ``liao`` and ``cheng-cspn``."""
    from msdpn_models.architectures import BUILTIN_MODELS

    for name, builder, card in BUILTIN_MODELS:
        registry.add(name, builder, card)
