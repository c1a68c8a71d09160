"""``msdpn-bench plugins``: the model plugins found, their distributions, versions and models,
and the ones that failed to load with their error (from :func:`msdpn_models.plugin_report`)."""

from __future__ import annotations

import warnings
from typing import Any

import msdpn_models
from msdpn_core.errors import MsdpnError, one_line
from msdpn_models import PluginReport, PluginWarning, RegistryError
from msdpn_models.registry import DISABLE_ENV


class PluginsError(MsdpnError, RuntimeError):
    """The registry refused to load (strict mode and a broken plugin)."""


def load_report() -> PluginReport:
    """The registry's report; skipped plugins are listed in it rather than warned about."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PluginWarning)
        try:
            return msdpn_models.plugin_report()
        except RegistryError as exc:
            raise PluginsError(one_line(exc)) from None


def as_json(report: PluginReport) -> dict[str, Any]:
    """``{"plugins": [...], "failures": [...], "third_party_disabled", "strict"}``."""
    return {
        "plugins": [{"distribution": p.distribution, "version": p.version, "entry_point": p.entry_point,
                     "models": list(p.models)} for p in report.plugins],
        "failures": [{"distribution": f.distribution, "version": f.version, "entry_point": f.entry_point,
                      "error": f.error} for f in report.failures],
        "third_party_disabled": report.third_party_disabled, "strict": report.strict,
    }


def as_text(report: PluginReport) -> str:
    """One line per plugin (distribution, version, entry point), its models indented below with
    their backbones, then the failures with their errors."""
    lines = [f"{len(report.plugins)} model plugin(s) loaded:"]
    for p in report.plugins:
        lines.append(f"  {p.distribution} {p.version}  (entry point {p.entry_point})")
        for name in p.models:
            card = msdpn_models.get_card(name)
            what = ", ".join(x for x in (card.backbone, "inputs " + "/".join(card.input_methods)) if x)
            lines.append(f"    {name:<16} {what}")
    if report.failures:
        lines.append(f"{len(report.failures)} plugin(s) failed to load:")
        for f in report.failures:
            lines.append(f"  {f.distribution} {f.version}  (entry point {f.entry_point})")
            lines.append(f"    {f.error}")
    else:
        lines.append("no plugin failed to load")
    if report.third_party_disabled:
        lines.append(f"third-party plugins are disabled ({DISABLE_ENV} is set)")
    return "\n".join(lines) + "\n"

