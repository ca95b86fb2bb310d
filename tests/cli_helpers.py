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


def failing_after(real: Any, n: int, error: BaseException) -> Any:
    """An estimator factory (stand-in for ``pipeline.make_estimator``) whose estimators raise
    ``error`` at their ``n``-th frame, after ``n`` good ones."""

    class Failing:
        def __init__(self, cfg: Any) -> None:
            self.inner = real(cfg)
            self.n = 0

        def update(self, frame: Any) -> Any:
            if self.n == n:
                raise error
            self.n += 1
            return self.inner.update(frame)

        def snapshot(self) -> Any:
            return self.inner.snapshot()

        def result(self) -> Any:
            return self.inner.result()

    return Failing
