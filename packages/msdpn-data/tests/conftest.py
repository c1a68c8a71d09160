"""Shared fixtures of the msdpn-data tests."""

from __future__ import annotations

from collections.abc import Callable

import pytest
from click.testing import Result


def _one_line_error(result: Result, *needles: str) -> None:
    assert result.exit_code == 1, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.fixture(scope="session")
def one_line_error() -> Callable[..., None]:
    """``one_line_error(result, *needles)``: the command failed with exit code 1 and one line
    ``error: ...`` on stderr holding every needle."""
    return _one_line_error


from msdpn_test_helpers.disk import small_disk  # noqa: E402, F401 - the fixture, for every test here
