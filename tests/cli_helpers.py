"""Shared assertions of the CLI tests."""

from __future__ import annotations

from typing import Any


def one_line_error(res: Any) -> str:
    """The single output line of a CLI result that must be a clean error (exit 2, no traceback)."""
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    lines = [ln for ln in res.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, res.output
    return lines[0]
