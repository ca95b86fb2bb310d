"""The RBPF's motion step reads its noise from ``motion.*`` (``motion.model``; GMapping's srr/srt/str/stt
moved there from ``rbpf.*``)."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d.config import build_config
from slam2d.filters.rbpf import RaoBlackwellizedPF
from slam2d.motion.odometry import sample_motion_model_gmapping, sample_motion_model_odometry

ODOM_PREV = np.array([1.0, 2.0, 0.3])
ODOM_CUR = np.array([1.4, 2.3, 0.5])


def _moved(sets: list[str]) -> tuple[RaoBlackwellizedPF, np.ndarray]:
    pf = RaoBlackwellizedPF(build_config(None, ["rbpf.n_particles=50", "seed=3", *sets]))
    start = pf.poses.copy()
    pf._prev_odom = ODOM_PREV.copy()
    pf._move(ODOM_CUR)
    return pf, start


@pytest.mark.parametrize("key", ["motion", "rbpf"])
def test_gmapping_model_uses_motion_noise(key: str) -> None:
    """``motion.model=gmapping`` (or its old spelling) samples GMapping's model with ``motion.*``."""
    model = "model" if key == "motion" else "motion_model"
    sets = [
        f"{key}.{model}=gmapping",
        f"{key}.srr=0.3",
        f"{key}.srt=0.1",
        f"{key}.str_=0.05",
        f"{key}.stt=0.4",
    ]
    pf, start = _moved(sets)
    want = sample_motion_model_gmapping(
        np.random.default_rng(3), start, ODOM_PREV, ODOM_CUR, 0.3, 0.1, 0.05, 0.4
    )
    np.testing.assert_array_equal(pf.poses, want)


def test_thrun_model_is_the_default() -> None:
    pf, start = _moved(["motion.srr=5.0"])  # GMapping's gains do not matter to Thrun's model
    m = pf.cfg.motion
    want = sample_motion_model_odometry(
        np.random.default_rng(3), start, ODOM_PREV, ODOM_CUR, m.alphas, (m.min_std_xy, m.min_std_theta)
    )
    np.testing.assert_array_equal(pf.poses, want)
