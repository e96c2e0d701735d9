"""The robot's recent poses from odometry, interpolated at a window's perception time."""

from __future__ import annotations

import bisect
import math

from mmr.messages import Odometry


class OdometryError(ValueError):
    """An odometry message that cannot be used (named reason in `reason`)."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class PoseBuffer:
    """Poses (t, x, y, yaw) in one fixed frame, time-ordered, the last `horizon_s` seconds kept."""

    def __init__(self, frame: str, max_age_s: float, horizon_s: float = 10.0) -> None:
        self.frame = frame
        self.max_age_s = max_age_s
        self.horizon_s = horizon_s
        self._t: list[float] = []
        self._p: list[tuple[float, float, float]] = []

    def add(self, odom: Odometry) -> None:
        """Adds a pose; raises OdometryError for a wrong frame, non-finite values or time going back."""
        values = (odom.header.stamp, odom.x, odom.y, odom.yaw)
        if not all(math.isfinite(v) for v in values):
            raise OdometryError("odom_not_finite", f"odometry at t={odom.header.stamp}: non-finite value")
        if odom.header.frame_id != self.frame:
            raise OdometryError("odom_wrong_frame",
                                f"odometry in frame {odom.header.frame_id!r}, expected {self.frame!r}")
        t = odom.header.stamp
        if self._t and t < self._t[-1]:
            raise OdometryError("odom_time_backwards", f"odometry at t={t} after t={self._t[-1]}")
        self._t.append(t)
        self._p.append((odom.x, odom.y, odom.yaw))
        cut = bisect.bisect_left(self._t, t - self.horizon_s)
        if cut > 0:
            del self._t[:cut], self._p[:cut]

    @property
    def latest_t(self) -> float:
        """The stamp of the newest pose (-inf before the first)."""
        return self._t[-1] if self._t else -math.inf

    def pose_at(self, t: float) -> tuple[float, float, float] | None:
        """The pose at time t (interpolated), or None when no pose lies within max_age_s of t."""
        if not self._t:
            return None
        i = bisect.bisect_left(self._t, t)
        if i < len(self._t) and self._t[i] == t:
            return self._p[i]
        if 0 < i < len(self._t):
            t0, t1 = self._t[i - 1], self._t[i]
            if t1 - t0 > 2 * self.max_age_s:
                return None
            a = (t - t0) / (t1 - t0)
            (x0, y0, w0), (x1, y1, w1) = self._p[i - 1], self._p[i]
            dw = math.remainder(w1 - w0, 2 * math.pi)
            return (x0 + a * (x1 - x0), y0 + a * (y1 - y0), math.remainder(w0 + a * dw, 2 * math.pi))
        j = 0 if i == 0 else len(self._t) - 1
        return self._p[j] if abs(self._t[j] - t) <= self.max_age_s else None
