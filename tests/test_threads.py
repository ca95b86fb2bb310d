"""The kernels' thread count: the idle cores, ``$SLAM2D_THREADS``, capped by numba's pool."""

from __future__ import annotations

import numba
import pytest

from slam2d import threads
from slam2d.errors import ConfigError


@pytest.fixture(autouse=True)
def _restore() -> object:
    before = numba.get_num_threads()
    yield None
    numba.set_num_threads(before)


def test_requested_count_is_capped_by_the_pool() -> None:
    top = int(numba.config.NUMBA_NUM_THREADS)
    assert threads.choose_threads(top + 5) == top
    assert numba.get_num_threads() == top
    assert threads.choose_threads(1) == 1
    assert numba.get_num_threads() == 1


def test_environment_variable_sets_the_count(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(threads.ENV_VAR, "1")
    assert threads.choose_threads() == 1


@pytest.mark.parametrize("text", ["0", "-2", "two", "1.5"])
def test_bad_environment_value_names_the_variable(monkeypatch: pytest.MonkeyPatch, text: str) -> None:
    monkeypatch.setenv(threads.ENV_VAR, text)
    with pytest.raises(ConfigError, match="SLAM2D_THREADS"):
        threads.choose_threads()


def test_busy_machine_gets_one_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(threads.ENV_VAR, raising=False)
    monkeypatch.setattr(threads.os, "cpu_count", lambda: 4)
    monkeypatch.setattr(threads.os, "getloadavg", lambda: (3.9, 0.0, 0.0))
    assert threads.idle_cores() == 1
    monkeypatch.setattr(threads.os, "getloadavg", lambda: (0.2, 0.0, 0.0))
    assert threads.idle_cores() == 4
    monkeypatch.setattr(threads.os, "getloadavg", lambda: (9.0, 0.0, 0.0))
    assert threads.idle_cores() == 1
