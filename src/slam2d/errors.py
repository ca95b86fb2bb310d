"""Exception hierarchy. The CLI turns every :class:`Slam2dError` into a one-line message."""

from __future__ import annotations


class Slam2dError(Exception):
    """Base class of every error slam2d raises on purpose."""


class InputError(Slam2dError):
    """Bad input data: names the file and, where known, the line or message index."""

    def __init__(self, path: object, message: str, line: int | None = None, what: str = "line") -> None:
        self.path = str(path)
        self.line = line
        self.what = what
        self.reason = message
        where = f"{self.path}" if line is None else f"{self.path}:{what} {line}"
        super().__init__(f"{where}: {message}")


class ConfigError(Slam2dError):
    """A configuration value is wrong: names the field."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"config field '{field}': {message}")


class EstimatorError(Slam2dError):
    """An estimator could not proceed (for example, a scan with no valid beams at start-up)."""


class MapError(Slam2dError):
    """A map cannot be built as asked (for example, it would exceed ``grid.max_cells``)."""


class SimulationError(Slam2dError):
    """The simulator was asked for something it cannot produce."""


class SweepError(Slam2dError):
    """A sweep or benchmark cannot run as asked (a bad sweep file, a missing log, no backend)."""
