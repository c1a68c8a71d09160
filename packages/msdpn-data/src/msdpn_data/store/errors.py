"""Errors of the store: every one names the path (and frame) and the problem, on one line."""

from __future__ import annotations

from msdpn_core.errors import MsdpnError


class StoreError(MsdpnError, ValueError):
    """A store is missing, unreadable, foreign, of another schema version, or given bad data."""


class StoreIncompleteError(StoreError):
    """A store whose conversion never finished; the message names the command that resumes it."""
