"""The model registry: plugins found by entry point, one by one, behind ``create_model``.

Every model, built-in or third-party, comes from a plugin named by an entry point of the group
``msdpn.models`` (:mod:`msdpn_models.hookspecs`). The entry points are loaded here one at a
time rather than with pluggy's ``load_setuptools_entrypoints``, which stops at the first broken
plugin: a plugin that fails to import, whose hook raises, or that registers a bad model is
dropped as a whole (none of its models stay, its hooks are unregistered) with a
:class:`PluginWarning` naming its distribution and the error. That holds for any
``BaseException`` of the plugin's (a ``SystemExit`` too) but ``KeyboardInterrupt``; a builder
raising one is a :class:`RegistrationError`. Environment variables, read at
load time:

- ``MSDPN_PLUGINS_STRICT=1``: such a plugin raises :class:`PluginLoadError` instead.
- ``MSDPN_DISABLE_PLUGINS=1``: only the built-in plugin (``msdpn_models.builtin``) is loaded.

The default registry is loaded on the first call of :func:`list_models`, :func:`create_model`,
:func:`get_card` or :func:`plugin_report` and cached; :func:`reload_plugins` forgets it.
"""

from __future__ import annotations

import difflib
import fnmatch
import importlib.metadata
import inspect
import os
import re
import warnings
import weakref
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import pluggy
from msdpn_core.errors import one_line

from msdpn_models import hookspecs
from msdpn_models.cards import ModelCard

if TYPE_CHECKING:
    import torch

STRICT_ENV = "MSDPN_PLUGINS_STRICT"
DISABLE_ENV = "MSDPN_DISABLE_PLUGINS"
#: The entry-point value of the built-in plugin, the one plugin ``MSDPN_DISABLE_PLUGINS`` keeps.
BUILTIN_PLUGIN = "msdpn_models.builtin"

_NAME_RE = re.compile(r"[a-z0-9][a-z0-9._-]*\Z")
_HOOK = "msdpn_register_models"

#: The card of every module a registry built and still alive (:func:`card_of`).
_BUILT: weakref.WeakKeyDictionary[Any, ModelCard] = weakref.WeakKeyDictionary()


class RegistryError(Exception):
    """Base of the registry's errors. Messages are one line, fit to print without a traceback."""


class UnknownModelError(RegistryError, KeyError):
    """No model of that name is registered; the message lists close matches."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class ModelConfigError(RegistryError, ValueError):
    """``create_model`` got an input method or config keys the model does not take."""


class RegistrationError(RegistryError, ValueError):
    """A plugin registered a bad model (name, builder, card) or has bad hooks."""


class DuplicateModelError(RegistrationError):
    """A model name is taken; the message names both sources."""


class PluginLoadError(RegistryError, RuntimeError):
    """Strict mode only: a plugin failed to load. The original error is the ``__cause__``."""


class PluginWarning(UserWarning):
    """A plugin failed to load and was skipped."""


@dataclass(frozen=True)
class PluginSource:
    """Where a plugin comes from.

    Attributes:
        entry_point: ``"name = value"`` as in the distribution's ``entry_points.txt``.
        distribution: the distribution's name, e.g. ``"msdpn-example-plugin"``.
        version: the distribution's version.
    """

    entry_point: str
    distribution: str
    version: str

    def __str__(self) -> str:
        return f"{self.distribution} {self.version} (entry point {self.entry_point!r})"


@dataclass(frozen=True)
class PluginInfo(PluginSource):
    """A loaded plugin and the names of the models it added (sorted)."""

    models: tuple[str, ...] = ()


@dataclass(frozen=True)
class PluginFailure(PluginSource):
    """A plugin that was skipped, and why (``"ExceptionType: message"``, one line)."""

    error: str = ""


@dataclass(frozen=True)
class PluginReport:
    """What the registry loaded: printed by ``msdpn-bench plugins``.

    Attributes:
        plugins: loaded plugins, the built-in one first.
        failures: skipped plugins.
        third_party_disabled: ``MSDPN_DISABLE_PLUGINS`` was set, so only the built-in was loaded.
        strict: ``MSDPN_PLUGINS_STRICT`` was set.
    """

    plugins: tuple[PluginInfo, ...]
    failures: tuple[PluginFailure, ...]
    third_party_disabled: bool = False
    strict: bool = False


@dataclass(frozen=True)
class ModelEntry:
    """One registered model: its builder, card and the plugin that added it."""

    name: str
    builder: Callable[..., Any]
    card: ModelCard
    source: PluginSource

    def build(self, **config: Any) -> torch.nn.Module:
        """Check ``config`` against the card and the builder's signature, then call the builder.

        ``input_method`` defaults to ``card.defaults["input_method"]`` or else the card's first
        input method, and is always passed to the builder.

        Raises:
            ModelConfigError: an input method the card does not list, a key the builder does
                not accept, or a required key that is missing.
            RegistrationError: the builder returned something other than a ``torch.nn.Module``.
        """
        import torch  # here, so that listing models does not need torch

        card = self.card
        default_method = card.defaults.get("input_method", card.input_methods[0])
        method = config.setdefault("input_method", default_method)
        if method not in card.input_methods:
            raise ModelConfigError(
                f"model {self.name!r} does not take input_method={method!r}; "
                f"it takes {', '.join(card.input_methods)}"
            )
        accepted, open_ended, required = _keywords(inspect.signature(self.builder))
        unknown = sorted(set(config) - accepted)
        if unknown and not open_ended:
            hints = [m for key in unknown for m in difflib.get_close_matches(key, accepted, 1)]
            hint = f" (did you mean {', '.join(hints)}?)" if hints else ""
            raise ModelConfigError(
                f"model {self.name!r} got unknown config key(s) {', '.join(unknown)}{hint}; "
                f"accepted keys: {', '.join(sorted(accepted))}"
            )
        missing = sorted(required - set(config))
        if missing:
            raise ModelConfigError(f"model {self.name!r} needs config key(s) {', '.join(missing)}")
        try:
            model = self.builder(**config)
        except (Exception, KeyboardInterrupt):
            raise
        except BaseException as exc:  # SystemExit and the like: a plugin cannot end the host
            raise RegistrationError(
                f"builder of model {self.name!r} from {self.source} raised "
                f"{one_line(exc, with_type=True)}"
            ) from exc
        if not isinstance(model, torch.nn.Module):
            raise RegistrationError(
                f"builder of model {self.name!r} from {self.source} returned "
                f"{type(model).__name__}, not a torch.nn.Module"
            )
        _BUILT[model] = card
        return model


def _keywords(signature: inspect.Signature) -> tuple[set[str], bool, set[str]]:
    """(keywords accepted, whether ``**kwargs`` takes any other, keywords without a default)."""
    by_keyword = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    params = [p for p in signature.parameters.values() if p.kind in by_keyword]
    open_ended = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in signature.parameters.values())
    required = {p.name for p in params if p.default is inspect.Parameter.empty}
    return {p.name for p in params}, open_ended, required


class _Registrar:
    """The ``registry`` argument of one plugin's hook: stages its models until the hook returns."""

    hook_version = hookspecs.HOOK_VERSION

    def __init__(self, source: PluginSource, taken: Mapping[str, ModelEntry]) -> None:
        self._source = source
        self._taken = taken
        self.entries: dict[str, ModelEntry] = {}
        self.error: RegistrationError | None = None
        self.closed = False

    def add(self, name: str, builder: Callable[..., Any], card: ModelCard) -> None:
        """Validate and stage one model; see :meth:`msdpn_models.hookspecs.ModelRegistrar.add`."""
        try:
            entry = self._check(name, builder, card)
        except RegistrationError as exc:
            # Remembered, so that a plugin catching the error still gets dropped.
            self.error = self.error or exc
            raise
        self.entries[name] = entry

    def _check(self, name: Any, builder: Any, card: Any) -> ModelEntry:
        if self.closed:
            raise RegistrationError(f"registry.add({name!r}) called after {_HOOK} returned")
        if not isinstance(name, str) or not _NAME_RE.match(name):
            raise RegistrationError(
                f"model name {name!r} is not a lower-case name such as 'my-net' "
                "(letters, digits, '.', '_', '-')"
            )
        if name in self.entries:
            raise DuplicateModelError(f"model name {name!r} is registered twice by {self._source}")
        if name in self._taken:
            raise DuplicateModelError(
                f"model name {name!r} from {self._source} is already registered by "
                f"{self._taken[name].source}"
            )
        if not callable(builder):
            raise RegistrationError(
                f"builder of model {name!r} is a {type(builder).__name__}, not callable"
            )
        if not isinstance(card, ModelCard):
            raise RegistrationError(
                f"card of model {name!r} is a {type(card).__name__}, not a msdpn_models.ModelCard"
            )
        if card.name != name:
            raise RegistrationError(f"model {name!r} is registered with the card of {card.name!r}")
        if not card.input_methods:
            raise RegistrationError(f"card of model {name!r} lists no input methods")
        no_channels = [m for m in card.input_methods if m not in card.channels]
        if no_channels:
            raise RegistrationError(
                f"card of model {name!r} gives no channels for input method(s) "
                f"{', '.join(no_channels)}"
            )
        default_method = card.defaults.get("input_method", card.input_methods[0])
        if default_method not in card.input_methods:
            raise RegistrationError(
                f"card of model {name!r}: default input_method {default_method!r} is not one of "
                f"its input methods {', '.join(card.input_methods)}"
            )
        try:
            signature = inspect.signature(builder)
        except (TypeError, ValueError) as exc:
            raise RegistrationError(f"builder of model {name!r} has no signature: {exc}") from exc
        accepted, open_ended, _ = _keywords(signature)
        refused = sorted({"input_method", *card.defaults} - accepted)
        if refused and not open_ended:
            raise RegistrationError(
                f"builder of model {name!r} does not accept the keyword(s) {', '.join(refused)} "
                "(input_method and every key of card.defaults)"
            )
        return ModelEntry(name, builder, card, self._source)


def _source(ep: importlib.metadata.EntryPoint) -> PluginSource:
    dist = ep.dist
    return PluginSource(
        entry_point=f"{ep.name} = {ep.value}",
        distribution=dist.name if dist is not None else "<unknown distribution>",
        version=dist.version if dist is not None else "?",
    )


def _env_flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() in ("1", "true", "yes", "on")


class ModelRegistry:
    """Models by name, the plugins that added them, and the plugins that failed.

    Most code uses the module-level functions, which share one registry loaded from the
    installed entry points. A fresh ``ModelRegistry()`` is empty; fill it with
    :meth:`register_plugin` (tests) or build one with :meth:`from_entry_points`.
    """

    def __init__(self) -> None:
        self.plugin_manager = pluggy.PluginManager(hookspecs.PROJECT_NAME)
        self.plugin_manager.add_hookspecs(hookspecs)
        self._entries: dict[str, ModelEntry] = {}
        self._plugins: list[PluginInfo] = []
        self._failures: list[PluginFailure] = []
        self.strict = False
        self.third_party_disabled = False

    @classmethod
    def from_entry_points(cls, *, strict: bool = False, builtin_only: bool = False) -> ModelRegistry:
        """Load every plugin of the group ``msdpn.models``, the built-in one first.

        Args:
            strict: raise :class:`PluginLoadError` on the first plugin that fails, instead of
                warning and skipping it.
            builtin_only: load only the built-in plugin.
        """
        registry = cls()
        registry.strict, registry.third_party_disabled = strict, builtin_only
        eps = importlib.metadata.entry_points(group=hookspecs.ENTRY_POINT_GROUP)
        # Built-in first, so a clash always blames the newcomer; then a stable order.
        ordered = sorted(eps, key=lambda ep: (ep.value != BUILTIN_PLUGIN, str(_source(ep))))
        for ep in ordered:
            if builtin_only and ep.value != BUILTIN_PLUGIN:
                continue
            source = _source(ep)
            try:
                registry.register_plugin(ep.load(), source)
            except KeyboardInterrupt:  # the user's own: it stops the host, as asked
                raise
            except BaseException as exc:  # SystemExit and the like too: a plugin cannot end the host
                registry._skip(source, exc)
        return registry

    def register_plugin(self, plugin: object, source: PluginSource) -> tuple[str, ...]:
        """Register one plugin and call its hook; all or nothing.

        Args:
            plugin: a module or object with hook implementations marked with
                :data:`msdpn_models.hookspecs.hookimpl`.
            source: where it comes from, used in messages and in :meth:`report`.

        Returns:
            The names of the models it added, sorted.

        Raises:
            RegistrationError: bad hooks, a declared ``MSDPN_HOOK_VERSION`` other than
                :data:`~msdpn_models.hookspecs.HOOK_VERSION`, or a refused ``registry.add``.
            Exception: whatever the plugin's hook raised. In every case the registry and the
                plugin manager are left as they were.
        """
        declared = getattr(plugin, "MSDPN_HOOK_VERSION", hookspecs.HOOK_VERSION)
        if declared != hookspecs.HOOK_VERSION:
            raise RegistrationError(
                f"plugin is written for hook version {declared!r}; this msdpn-models "
                f"speaks hook version {hookspecs.HOOK_VERSION}"
            )
        pm = self.plugin_manager
        name = str(source)
        registrar = _Registrar(source, self._entries)
        try:
            pm.register(plugin, name=name)  # pluggy checks the hooks' arguments against the specs
            hooks = {caller.name: caller for caller in pm.get_hookcallers(plugin) or ()}
            unknown = sorted(h for h, caller in hooks.items() if not caller.has_spec())
            if unknown:
                raise RegistrationError(
                    f"implements unknown hook(s) {', '.join(unknown)}; hook version "
                    f"{hookspecs.HOOK_VERSION} has only {_HOOK}"
                )
            if _HOOK not in hooks:
                raise RegistrationError(
                    f"implements no {_HOOK} (mark it with msdpn_models.hookimpl)"
                )
            others = [p for p in pm.get_plugins() if p is not plugin]
            pm.subset_hook_caller(_HOOK, remove_plugins=others)(registry=registrar)
            registrar.closed = True
            if registrar.error is not None:
                raise registrar.error
        except BaseException:
            registrar.closed = True
            if pm.get_plugin(name) is plugin:
                pm.unregister(name=name)
            raise
        self._entries.update(registrar.entries)
        models = tuple(sorted(registrar.entries))
        self._plugins.append(PluginInfo(**vars(source), models=models))
        return models

    def _skip(self, source: PluginSource, exc: BaseException) -> None:
        error = one_line(exc, with_type=True)
        self._failures.append(PluginFailure(**vars(source), error=error))
        message = f"msdpn: skipped model plugin {source}: {error}"
        if self.strict:
            raise PluginLoadError(f"{message} (strict mode, {STRICT_ENV} is set)") from exc
        warnings.warn(f"{message} (set {STRICT_ENV}=1 to make this an error)", PluginWarning,
                      stacklevel=2)

    def names(self, pattern: str | Iterable[str] = "*") -> list[str]:
        """Registered model names matching ``pattern`` (:func:`list_models`), sorted."""
        patterns = [pattern] if isinstance(pattern, str) else list(pattern)
        return sorted(n for n in self._entries if any(fnmatch.fnmatchcase(n, p) for p in patterns))

    def entry(self, name: str) -> ModelEntry:
        """The entry of ``name``.

        Raises:
            UnknownModelError: no such model; the message lists close matches.
        """
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            pass
        close = difflib.get_close_matches(str(name), self._entries, n=3)
        hint = f"did you mean {', '.join(close)}? " if close else ""
        known = ", ".join(self.names()) or "none"
        failed = (f"; {len(self._failures)} plugin(s) failed to load (msdpn-bench plugins)"
                  if self._failures else "")
        raise UnknownModelError(f"unknown model {name!r}: {hint}known models: {known}{failed}")

    def create_model(self, name: str, **config: Any) -> torch.nn.Module:
        """Build model ``name``; see :func:`create_model`."""
        return self.entry(name).build(**config)

    def card(self, name: str) -> ModelCard:
        """The model card of ``name`` (raises :class:`UnknownModelError`)."""
        return self.entry(name).card

    def report(self) -> PluginReport:
        """Loaded and skipped plugins."""
        return PluginReport(tuple(self._plugins), tuple(self._failures),
                            self.third_party_disabled, self.strict)


_default: ModelRegistry | None = None


def default_registry() -> ModelRegistry:
    """The shared registry, loaded from the installed entry points on first use."""
    global _default
    if _default is None:
        _default = ModelRegistry.from_entry_points(
            strict=_env_flag(STRICT_ENV), builtin_only=_env_flag(DISABLE_ENV)
        )
    return _default


def reload_plugins() -> None:
    """Forget the shared registry: the next call loads the entry points (and env vars) again."""
    global _default
    _default = None


def list_models(pattern: str | Iterable[str] = "*") -> list[str]:
    """Names of the registered models, sorted: every one, or those matching ``pattern``.

    Args:
        pattern: a shell-style wildcard (:mod:`fnmatch`, case-sensitive), e.g. ``"msdpn*"`` or
            ``"*-cspn"``, or several: a name matching any of them is listed (as timm's
            ``list_models`` filters).
    """
    return default_registry().names(pattern)


def card_of(model: Any) -> ModelCard | None:
    """The card of a module :func:`create_model` (or any :class:`ModelRegistry`) built, or
    ``None`` for a module built otherwise (a copy of one included)."""
    try:
        return _BUILT.get(model)
    except TypeError:  # not weakly referenceable: not a module at all
        return None


def get_card(name: str) -> ModelCard:
    """The :class:`~msdpn_models.cards.ModelCard` of model ``name``.

    Raises:
        UnknownModelError: no such model; the message lists close matches.
    """
    return default_registry().card(name)


def create_model(name: str, **config: Any) -> torch.nn.Module:
    """Build a registered model.

    Args:
        name: a name from :func:`list_models`.
        **config: keyword arguments of the model's builder, e.g. ``input_method="ref-d"``
            (``"rgb"``, ``"proj-d"`` or ``"ref-d"``; checked against the card).

    Returns:
        The model, called as ``model(rgb, depth=None, **extra)`` with rgb ``(B, 3, H, W)`` in
        [0, 1] and depth ``(B, 1, H, W)`` in metres, returning depth ``(B, 1, H, W)`` in metres.

    Raises:
        UnknownModelError: no such model.
        ModelConfigError: an input method or config key the model does not take.
    """
    return default_registry().create_model(name, **config)


def plugin_report() -> PluginReport:
    """The plugins loaded (name, distribution, version, models) and those skipped, with why."""
    return default_registry().report()
