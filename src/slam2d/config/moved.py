"""Keys that moved to another section.

The old spellings keep working for one release: :func:`slam2d.config.build_config` moves them to
their new place and logs one line per old key to the ``slam2d.config`` logger (printed on stderr
where logging is not set up), e.g. ``warning: config key rbpf.srr is deprecated; use motion.srr``.
"""

from __future__ import annotations

import logging
from typing import Any

MOVED_KEYS: dict[str, str] = {
    "rbpf.motion_model": "motion.model",
    "rbpf.srr": "motion.srr",
    "rbpf.srt": "motion.srt",
    "rbpf.str_": "motion.str_",
    "rbpf.stt": "motion.stt",
}
"""Old dotted key -> its new dotted key."""

log = logging.getLogger("slam2d.config")


def moved_message(old: str) -> str:
    """The warning line for the old key ``old``."""
    return f"warning: config key {old} is deprecated; use {MOVED_KEYS[old]}"


def warn_moved(old_keys: list[str]) -> None:
    """Log one warning line per distinct old key, in the order first used."""
    for old in dict.fromkeys(old_keys):
        log.warning(moved_message(old))


def rename_key(key: str) -> str:
    """The current spelling of the dotted ``key`` (itself unless it moved)."""
    return MOVED_KEYS.get(key, key)


def move_keys(data: dict[str, Any]) -> list[str]:
    """Move every old key of the nested mapping ``data`` to its new place, in place, and return the
    old keys found. Where the new key is given too, the new key's value is kept."""
    found: list[str] = []
    for old, new in MOVED_KEYS.items():
        old_section, old_name = old.split(".")
        section = data.get(old_section)
        if not isinstance(section, dict) or old_name not in section:
            continue
        value = section.pop(old_name)
        found.append(old)
        new_section, new_name = new.split(".")
        target = data.get(new_section)
        if target is None:
            target = data[new_section] = {}
        if isinstance(target, dict):
            target.setdefault(new_name, value)
    return found
