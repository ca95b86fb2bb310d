"""Odometry faults: notice when the wheel odometry and the scan matching disagree.

The graph estimator's tracking predicts each scan's pose from the odometry increment. Odometry
can fail in ways its noise model (``motion.*``) does not cover: it freezes (a stale source keeps
reporting the same pose while the robot moves or turns), it jumps (one step of metres), or it
drifts (a wheel slips or has the wrong scale). :class:`OdometryMonitor` runs three tests per
scan, all in the previous robot frame (m, m, rad; covariances in m², m·rad, rad²):

* **jump** (before tracking): the odometry increment against the constant-velocity prediction
  from the last tracked steps, squared Mahalanobis distance with the odometry step's covariance
  plus the prediction's (``graph.fault_cv_std_*`` + ``graph.fault_cv_accel`` dt²);
* **frozen** (before tracking): the odometry stopped changing at all right after it moved (and
  stays so) while the tracked velocity (the mean and the last step) is above
  ``graph.fault_stale_speed`` or ``fault_stale_turn_deg``;
* **disagreement** (after tracking): the tracked motion over the last scan and over the last
  ``graph.fault_test_scans`` scans against the odometry's over the same scans, squared
  Mahalanobis distance with the accumulated odometry covariance plus the tracking's (the ICP
  covariance at both ends, floored at ``graph.fault_min_std_*``; windows with a scan the
  tracking skipped are not compared). Along a direction the scan
  does not constrain (a corridor's axis) the ICP covariance is large, so only what the scan sees
  is compared.

The jump and frozen tests only raise a *suspicion*: the estimator then tracks the scan from the
constant-velocity prediction as well as from the odometry's and keeps the better-supported
result (:func:`prefer_cv`): the constant velocity's where the odometry's tracking failed, or
ended elsewhere without fitting the scan better; the odometry's where both found the same pose
(the scan holds either prediction, so the odometry was no fault to act on) or where the
constant velocity's tracking failed. Only a kept constant-velocity result that the
constant velocity also explains better than the odometry (:func:`nearer_cv`) confirms the
suspicion and opens a fault window (or extends the open one); the disagreement test opens one
directly. Inside a window every scan is tracked from both predictions, and one without a new
suspicion keeps the odometry's result unless its tracking failed; the window closes when the
odometry has agreed for ``graph.fault_window`` scans, after
``graph.fault_max_window`` scans in any case, or at once when the tracking from the constant
velocity fails (the odometry is the better guess then, and a velocity the tracking no longer
supports would feed the jump test). While it is open the odometry edges get the tracked
increments (with the prediction's loose covariance).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slam2d.config import GraphConfig

FloatArray = NDArray[np.float64]

__all__ = ["FaultWindow", "OdometryMonitor", "nearer_cv", "prefer_cv"]


@dataclass
class FaultWindow:
    """One stretch of scans over which the odometry was not trusted.

    Attributes:
        scan: index of the scan at which the fault was noticed (the estimator's frame count).
        stamp: its timestamp (s).
        kind: ``"jump"``, ``"frozen"`` or ``"disagreement"`` (the test that opened it).
        mahalanobis: that test's squared Mahalanobis distance (``inf`` for ``"frozen"``).
        size_xy: the disagreement's translation (m): odometry step minus prediction (jump), the
            prediction's step (frozen) or tracked minus odometry motion (disagreement).
        size_deg: ... and its rotation (deg).
        end_scan: the last scan of the window.
        detections: how many scans' tests fired inside it.
    """

    scan: int
    stamp: float
    kind: str
    mahalanobis: float
    size_xy: float
    size_deg: float
    end_scan: int
    detections: int = 1

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON-able values (``inf`` becomes ``None``)."""
        d = asdict(self)
        if not np.isfinite(self.mahalanobis):
            d["mahalanobis"] = None
        return d


def _mahalanobis(e: FloatArray, cov: FloatArray) -> float:
    """``e^T cov^-1 e`` for a ``(3,)`` error and a symmetric positive-definite ``(3, 3)``
    covariance (the cofactor inverse in floats: per-scan numpy calls cost more than the maths)."""
    a, b, c = float(cov[0, 0]), float(cov[0, 1]), float(cov[0, 2])
    d, f, i = float(cov[1, 1]), float(cov[1, 2]), float(cov[2, 2])
    A, B, C = d * i - f * f, c * f - b * i, b * f - c * d
    det = a * A + b * B + c * C
    D, F, Ii = a * i - c * c, b * c - a * f, a * d - b * b
    x, y, z = float(e[0]), float(e[1]), float(e[2])
    q = A * x * x + D * y * y + Ii * z * z + 2.0 * (B * x * y + C * x * z + F * y * z)
    return q / det


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _compose(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a ⊕ b`` for single poses (:func:`slam2d.geometry.compose`, in floats)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], _wrap(float(a[2] + b[2]))])


def _between(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a⁻¹ ⊕ b`` for single poses (:func:`slam2d.geometry.between`, in floats)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = float(b[0] - a[0]), float(b[1] - a[1])
    return np.array([c * dx + s * dy, -s * dx + c * dy, _wrap(float(b[2] - a[2]))])


def _chain(steps: list[tuple[float, ...]]) -> tuple[FloatArray, FloatArray]:
    """The relative pose ``(3,)`` over a chain of increments and its first-order covariance
    ``(3, 3)`` in the chain's first frame: :func:`slam2d.motion.covariance.compound` step by
    step, in floats. Each step is ``(dx, dy, dth, xx, xy, xth, yy, yth, thth)``: the increment
    (previous robot frame) and its covariance's upper triangle."""
    x = y = t = 0.0
    xx = xy = xt = yy = yt = tt = 0.0
    for bx, by, bt, cxx, cxy, cxt, cyy, cyt, ctt in steps:
        c, s = math.cos(t), math.sin(t)
        p, q = -s * bx - c * by, c * bx - s * by  # d(position) / d(heading)
        xx, xy, yy = (
            xx + 2.0 * p * xt + p * p * tt,
            xy + q * xt + p * yt + p * q * tt,
            yy + 2.0 * q * yt + q * q * tt,
        )
        xt, yt = xt + p * tt, yt + q * tt
        cc, ss, cs = c * c, s * s, c * s
        xx += cc * cxx - 2.0 * cs * cxy + ss * cyy
        xy += cs * cxx + (cc - ss) * cxy - cs * cyy
        yy += ss * cxx + 2.0 * cs * cxy + cc * cyy
        xt += c * cxt - s * cyt
        yt += s * cxt + c * cyt
        tt += ctt
        x, y, t = x + c * bx - s * by, y + s * bx + c * by, t + bt
    cov = np.array([[xx, xy, xt], [xy, yy, yt], [xt, yt, tt]])
    return np.array([x, y, _wrap(t)]), cov


def prefer_cv(
    g: GraphConfig,
    odo: tuple[FloatArray, bool, float],
    cv: tuple[FloatArray, bool, float],
    suspected: bool = True,
) -> bool:
    """Which of two trackings of one scan to keep: ``odo`` from the odometry's prediction, ``cv``
    from the constant-velocity one, each ``(world pose, tracking succeeded, fit)`` (the fraction
    of the scan's points near the target). The constant velocity's is kept when its tracking
    succeeded and the odometry's failed, or, for a ``suspected`` step (the jump or frozen test
    fired), when the two ended apart (beyond ``graph.fault_agree_xy`` / ``fault_agree_deg``) and
    the odometry's does not fit the scan better by more than ``graph.fault_fit_margin`` (a tie,
    e.g. along a corridor's axis, leaves the suspicion standing). Otherwise the odometry's is
    kept: where both found the same pose the scan holds either prediction, and inside a fault
    window a scan nobody suspects keeps the odometry's result unless its tracking failed."""
    (pa, oka, fa), (pb, okb, fb) = odo, cv
    if not okb:
        return False
    if not oka:
        return True
    d = _between(pa, pb)
    if float(np.hypot(d[0], d[1])) <= g.fault_agree_xy and abs(float(d[2])) <= np.deg2rad(g.fault_agree_deg):
        return False
    return suspected and fb + g.fault_fit_margin >= fa


def nearer_cv(
    pose: FloatArray,
    odo: tuple[FloatArray, FloatArray],
    cv: tuple[FloatArray, FloatArray],
) -> bool:
    """Whether the kept tracking result ``pose`` (world) is explained better by the
    constant-velocity prediction ``cv`` than by the odometry's ``odo``, each ``(predicted world
    pose, its covariance (3, 3), world frame)``: the larger Gaussian likelihood (squared
    Mahalanobis distance plus the log-determinant, so that a prediction made vague by a long
    gap between stamps explains nothing for free). A result that fits the scan better from the
    constant velocity but lands where the odometry said (its prediction was right, the velocity
    wrong) confirms no fault."""

    def nll(pred: FloatArray, cov: FloatArray) -> float:
        e = np.asarray(pose, dtype=np.float64) - pred
        e[2] = _wrap(float(e[2]))
        return _mahalanobis(e, cov) + math.log(max(float(np.linalg.det(cov)), 1e-300))

    return nll(*cv) < nll(*odo)


def _rot(theta: float) -> FloatArray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class OdometryMonitor:
    """The odometry checks of :mod:`slam2d.graph.odometry_faults` for one run.

    Per scan ``k`` (``k >= 1``): :meth:`screen` with the odometry increment before tracking (it
    says whether to predict with :meth:`cv_step` instead), then :meth:`observe` with the tracked
    world pose.
    """

    def __init__(self, g: GraphConfig) -> None:
        self.g = g
        n = max(g.fault_test_scans, 1)
        # Per scan, newest last: the tracked poses chained from the tracked steps in a frame of
        # their own over the last n + 1 scans (steps, not world poses: a loop closure moves the
        # world poses), the last n odometry steps with their covariances (previous robot frame,
        # as floats), and the tracking ICP's covariance in the scan's robot frame.
        self._trk: deque[FloatArray] = deque([np.zeros(3)], maxlen=n + 1)
        self._odo: deque[tuple[float, ...]] = deque(maxlen=n)
        self._icp_cov: deque[FloatArray] = deque([np.zeros((3, 3))], maxlen=n + 1)
        self._floor = np.diag([g.fault_min_std_xy, g.fault_min_std_xy, np.deg2rad(g.fault_min_std_deg)]) ** 2
        self._count = 0  # scans observed
        self._last_skip = 0  # the last of them the tracking skipped (the first has no ICP)
        # the last tracked steps (previous robot frame) and their durations (s): the velocity is
        # their sum over the summed time (robust to irregular stamps, unlike a mean of ratios)
        self._recent: deque[tuple[FloatArray, float]] = deque(maxlen=g.fault_cv_scans)
        self.windows: list[FaultWindow] = []
        self._open: FaultWindow | None = None
        self._quiet = 0  # scans since the last detection in the open window
        self._explained = False  # this scan's odometry step was flagged before tracking
        self._odo_moving = False  # the last odometry step moved (m/s, rad/s above the stale limits)
        self._frozen = False  # the odometry has been frozen (suspected) since then
        self._suspect: tuple[str, float, FloatArray] | None = None  # this scan's (kind, d2, error)
        self.refuted: dict[str, int] = {"jump": 0, "frozen": 0}  # suspicions the tracking dropped

    @property
    def suspected(self) -> bool:
        """:meth:`screen`'s jump or frozen test fired on this scan (not yet resolved)."""
        return self._suspect is not None

    @property
    def active(self) -> bool:
        """A fault window is open: predict with the constant velocity, not the odometry."""
        return self._open is not None

    def _twist(self, last: int | None = None) -> FloatArray | None:
        """The tracked velocity (m/s, m/s, rad/s) over the last ``last`` (default all) steps."""
        items = list(self._recent)[-last:] if last else list(self._recent)
        t = sum(d for _, d in items)
        if t <= 0.0:
            return None
        return np.sum([st for st, _ in items], axis=0) / t

    def cv_step(self, dt: float) -> tuple[FloatArray, FloatArray]:
        """The constant-velocity increment over ``dt`` s (previous robot frame) and its
        covariance: ``graph.fault_cv_std_*`` plus ``fault_cv_accel * dt²`` on every axis."""
        tw = self._twist()
        step = np.zeros(3) if tw is None else tw * dt
        g = self.g
        a = g.fault_cv_accel * dt * dt
        sx, st = g.fault_cv_std_xy + a, np.deg2rad(g.fault_cv_std_deg) + a
        return step, np.diag([sx * sx, sx * sx, st * st])

    def _moving(self, twist: FloatArray) -> bool:
        """``twist`` (m/s, m/s, rad/s) is above ``graph.fault_stale_speed`` or ``fault_stale_turn_deg``."""
        g = self.g
        return bool(
            np.hypot(twist[0], twist[1]) > g.fault_stale_speed
            or abs(twist[2]) > np.deg2rad(g.fault_stale_turn_deg)
        )

    def _detect(self, k: int, stamp: float, kind: str, d2: float, err: FloatArray) -> None:
        self._quiet = 0
        if self._open is not None:
            self._open.detections += 1
            self._open.end_scan = k
            return
        self._open = FaultWindow(
            k, stamp, kind, d2, float(np.hypot(err[0], err[1])), float(np.rad2deg(abs(err[2]))), k
        )
        self.windows.append(self._open)

    # -- the tests -------------------------------------------------------------------------
    def screen(self, k: int, stamp: float, dt: float, odo_step: FloatArray, odo_cov: FloatArray) -> bool:
        """Before tracking scan ``k``: the jump and frozen tests on the odometry increment
        ``odo_step`` (previous robot frame) with covariance ``odo_cov``, ``dt`` s after the previous
        scan. A test that fires is a *suspicion*, not yet a fault: :meth:`resolve` says, after the
        scan was tracked from both predictions, whether the tracking supports it. Returns whether
        to track from the constant-velocity prediction as well (a suspicion or an open window)."""
        self._explained = False
        self._suspect = None
        tw = self._twist()
        if tw is not None and dt > 0.0:
            cv, cv_cov = self.cv_step(dt)
            if not np.any(odo_step):  # frozen: the odometry did not change at all
                # ... right after it moved (or it has been suspected frozen since), while the robot
                # moves, on average and in the last tracked step (a robot braking to a stop slows
                # down first; a robot standing still is no fault, however its scan match jitters)
                onset = self._odo_moving or self._frozen
                last = self._twist(2)
                if onset and last is not None and self._moving(tw) and self._moving(last):
                    self._suspect = ("frozen", float("inf"), cv)
                    self._frozen = True
            else:
                e = odo_step - cv
                e[2] = _wrap(float(e[2]))
                d2 = _mahalanobis(e, odo_cov + cv_cov)
                if d2 > self.g.fault_gate:
                    self._suspect = ("jump", d2, e)
        if np.any(odo_step):
            self._frozen = False
        self._odo_moving = bool(dt > 0.0 and np.any(odo_step) and self._moving(np.asarray(odo_step) / dt))
        return self._suspect is not None or self.active

    def resolve(self, k: int, stamp: float, use_cv: bool, cv_tracked: bool, confirmed: bool = True) -> None:
        """After scan ``k`` was tracked from both predictions (only when :meth:`screen` returned
        True): ``use_cv`` whether the result from the constant-velocity prediction was kept (the
        tracking supports it better than the odometry's), ``cv_tracked`` whether that tracking
        succeeded at all, ``confirmed`` whether the kept result lies nearer the constant-velocity
        prediction than the odometry's (:func:`nearer_cv`). A kept and confirmed
        constant-velocity result confirms the suspicion (a fault window opens or is extended);
        otherwise the suspicion is dropped, and an open window closes when the tracking from the
        constant velocity failed (the odometry is the better guess then)."""
        s = self._suspect
        self._suspect = None
        if use_cv and (confirmed or s is None):
            if s is not None:
                self._detect(k, stamp, *s)
                self._explained = True
            return
        if s is not None:
            self.refuted[s[0]] += 1
        if not cv_tracked and self._open is not None:
            self._open.end_scan = max(self._open.scan, k - 1)
            self._open = None
            self._quiet = 0

    def observe(
        self,
        k: int,
        stamp: float,
        dt: float,
        odo_step: FloatArray,
        odo_cov: FloatArray,
        previous: FloatArray,
        pose: FloatArray,
        icp_cov: FloatArray | None,
    ) -> None:
        """After tracking scan ``k``: the previous scan's world pose ``previous`` and this one's
        ``pose`` (the same frame: before any graph update), and the tracking ICP's covariance
        ``icp_cov`` (world frame; ``None`` when the tracking fell back to the prediction). Runs the
        disagreement test, updates the velocity, and closes the open window after
        ``graph.fault_window`` quiet scans."""
        g = self.g
        trk = _between(previous, pose)
        if dt > 0.0:
            self._recent.append((trk, dt))
        # a flagged step counts as what the tracking says, so that the same fault is not found
        # again over the next fault_test_scans scans
        ostep = trk if self._explained else np.asarray(odo_step, dtype=np.float64)
        q = odo_cov
        upper = (q[0, 0], q[0, 1], q[0, 2], q[1, 1], q[1, 2], q[2, 2])
        self._odo.append(tuple(float(v) for v in (*ostep, *upper)))
        self._trk.append(_compose(self._trk[-1], trk))
        self._count += 1
        if icp_cov is None:
            self._last_skip = self._count
            self._icp_cov.append(np.zeros((3, 3)))
        else:
            r = _rot(-float(pose[2]))
            self._icp_cov.append(r @ icp_cov @ r.T)
        fired = self._explained
        if icp_cov is not None and not self._explained:
            floor = self._floor
            for n in sorted({1, len(self._trk) - 1}):
                if self._last_skip >= self._count - n:
                    continue  # a scan the tracking skipped: its re-acquisition is no odometry fault
                t_rel = _between(self._trk[-1 - n], self._trk[-1])
                o_rel, cov = _chain(list(self._odo)[-n:])
                r = _rot(float(t_rel[2]))
                c_trk = r @ self._icp_cov[-1] @ r.T + self._icp_cov[-1 - n]
                e = t_rel - o_rel
                e[2] = _wrap(float(e[2]))
                d2 = _mahalanobis(e, cov + c_trk + floor)
                if d2 > g.fault_gate:
                    self._detect(k, stamp, "disagreement", d2, e)
                    fired = True
                    break
        if self._open is not None:
            self._open.end_scan = k
            if not fired:
                self._quiet += 1
            # closed once the odometry agreed for fault_window scans, or after fault_max_window
            # scans in any case (a new detection then opens a new window)
            if self._quiet >= g.fault_window or k - self._open.scan + 1 >= g.fault_max_window:
                self._open = None
                self._quiet = 0

    # -- report ----------------------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        """``odometry_faults`` (windows), ``odometry_fault_scans`` (scans inside them) and the
        windows as dicts (``odometry_fault_windows``)."""
        return {
            "odometry_faults": len(self.windows),
            "odometry_fault_scans": int(sum(w.end_scan - w.scan + 1 for w in self.windows)),
            "odometry_fault_windows": [w.as_dict() for w in self.windows],
            "odometry_suspicions_dropped": dict(self.refuted),
        }
