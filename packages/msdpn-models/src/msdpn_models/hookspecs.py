"""The plugin contract of msdpn-models: every hook a model plugin may implement.

A model plugin is a module (or any object) named by an entry point of the group
``msdpn.models`` that implements :func:`msdpn_register_models` with the :data:`hookimpl` marker::

    # pyproject.toml of your distribution
    [project.entry-points."msdpn.models"]
    my-models = "my_package.plugin"

    # my_package/plugin.py
    from msdpn_models import ModelCard, hookimpl

    @hookimpl
    def msdpn_register_models(registry):
        registry.add("my-net", build_my_net, ModelCard(name="my-net", paper="...", summary="..."))

The built-in models are registered by ``msdpn_models.builtin`` through the very same hook and
the same entry-point group. See docs/plugins.md for the full walk-through.

Versioning: :data:`HOOK_VERSION` is bumped whenever a hook is added or removed, or a hook's
signature or the meaning of its arguments changes. A plugin may declare the version it was written for as a
module attribute ``MSDPN_HOOK_VERSION``; a plugin that declares another version is refused with
a message saying both versions, instead of failing later in a confusing way.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import pluggy

from msdpn_models.cards import ModelCard

#: The pluggy project name: the markers below only work with a plugin manager of this name.
PROJECT_NAME = "msdpn"

#: The version of the contract in this module. History: 1 = ``msdpn_register_models(registry)``;
#: 2 = the same hook, and the card says what msdpn-bench used to guess from the forward's
#: signature: ``takes_sparse`` (only such a model gets ``sparse=``), ``stage_outputs`` (only
#: such a model gets ``return_stages=True``) and ``input_sizes`` (the sizes it accepts).
HOOK_VERSION = 2

#: The entry-point group scanned for model plugins.
ENTRY_POINT_GROUP = "msdpn.models"

hookspec = pluggy.HookspecMarker(PROJECT_NAME)
hookimpl = pluggy.HookimplMarker(PROJECT_NAME)


class ModelRegistrar(Protocol):
    """What a plugin receives as ``registry``: the one place it may add models."""

    #: The :data:`HOOK_VERSION` of the msdpn-models that is loading the plugin.
    hook_version: int

    def add(self, name: str, builder: Callable[..., Any], card: ModelCard) -> None:
        """Register one model.

        Args:
            name: the registry name, lower case (``[a-z0-9][a-z0-9._-]*``), equal to ``card.name``
                and unique across every installed plugin.
            builder: ``builder(**config) -> torch.nn.Module``. It must accept the keyword
                ``input_method`` (one of ``card.input_methods``) and every key of
                ``card.defaults``. The module it returns is called as
                ``model(rgb, depth=None, **extra)`` with rgb ``(B, 3, H, W)`` in [0, 1] and depth
                ``(B, 1, H, W)`` in metres (0 = no value; ``None`` for ``input_method="rgb"``) and
                returns depth ``(B, 1, H, W)`` in metres, for any H and W. With
                ``input_method="ref-d"`` the output is ``depth`` plus a predicted residual.
            card: the model's :class:`~msdpn_models.cards.ModelCard`.

        Raises:
            msdpn_models.registry.RegistrationError: on a bad name, builder or card, or a name
                that is already taken. Any such error makes the loader drop the whole plugin.
        """
        ...


@hookspec
def msdpn_register_models(registry: ModelRegistrar) -> None:
    """Add this plugin's models with ``registry.add(name, builder, card)``.

    Called once per plugin when the registry first loads (on the first ``list_models()``,
    ``create_model()`` or ``get_card()``). Keep it cheap: import heavy code inside the builders,
    not here. If it raises, or any ``add`` is refused, none of the plugin's models are kept.
    Not ``firstresult``: each plugin adds its own names, and a name clash is an error, so no
    plugin can silently shadow another's model.
    """
