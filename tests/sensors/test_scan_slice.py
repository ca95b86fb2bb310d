"""``--scans A:B``: Python slice syntax over scan indices, refused clearly otherwise."""

from __future__ import annotations

import pytest

from slam2d.errors import ConfigError
from slam2d.sensors.scan_slice import parse_scan_slice, take_scans


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (":6815", slice(None, 6815)),
        ("6815:", slice(6815, None)),
        ("10:20", slice(10, 20)),
        ("-5:", slice(-5, None)),
    ],
)
def test_slices_parse_as_python_does(text: str, expected: slice) -> None:
    assert parse_scan_slice(text) == expected
    items = list(range(7000))
    assert take_scans(items, parse_scan_slice(text)) == items[expected]


@pytest.mark.parametrize("text", ["5", "1:2:3", "a:b", "1.5:", ""])
def test_bad_slices_name_the_option(text: str) -> None:
    with pytest.raises(ConfigError, match="--scans"):
        parse_scan_slice(text)


def test_an_empty_selection_is_refused() -> None:
    with pytest.raises(ConfigError, match="selects no scan of the log's 10"):
        take_scans(list(range(10)), slice(20, None))
