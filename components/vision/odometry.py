"""The robot's pose at a frame's perception time, from the odometry stream (kept a few seconds)."""

from __future__ import annotations

import bisect
import math

from mmr.messages import Odometry


class OdometryError(ValueError):
    """Odometry that cannot be used; `reason` is the short name it is counted under."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class Poses:
    """Time-ordered (t, x, y, yaw) of one fixed frame; the newest `horizon` seconds are kept."""

    def __init__(self, frame: str, max_age: float, horizon: float = 5.0) -> None:
        self.frame, self.max_age, self.horizon = frame, max_age, horizon
        self._t: list[float] = []
        self._p: list[tuple[float, float, float]] = []

    def add(self, odom: Odometry) -> None:
        """Raises OdometryError for another frame, a non-finite value or time going backwards."""
        t = odom.header.stamp
        if not all(math.isfinite(v) for v in (t, odom.x, odom.y, odom.yaw)):
            raise OdometryError("odom_not_finite", f"odometry at t={t}: a non-finite value")
        if odom.header.frame_id != self.frame:
            raise OdometryError(
                "odom_wrong_frame", f"odometry in {odom.header.frame_id!r}, expected {self.frame!r}"
            )
        if self._t and t < self._t[-1]:
            raise OdometryError("odom_time_backwards", f"odometry at t={t} after t={self._t[-1]}")
        self._t.append(t)
        self._p.append((odom.x, odom.y, odom.yaw))
        cut = bisect.bisect_left(self._t, t - self.horizon)
        if cut:
            del self._t[:cut], self._p[:cut]

    def at(self, t: float) -> tuple[float, float, float] | None:
        """The pose at t: interpolated between the poses around it, or the nearest one within max_age;
        None when there is none that near."""
        if not self._t:
            return None
        i = bisect.bisect_left(self._t, t)
        if 0 < i < len(self._t):
            t0, t1 = self._t[i - 1], self._t[i]
            if t1 - t0 <= 2 * self.max_age:
                a = (t - t0) / (t1 - t0) if t1 > t0 else 0.0
                (x0, y0, w0), (x1, y1, w1) = self._p[i - 1], self._p[i]
                w = w0 + a * math.remainder(w1 - w0, 2 * math.pi)
                return x0 + a * (x1 - x0), y0 + a * (y1 - y0), math.remainder(w, 2 * math.pi)
        j = min(range(max(0, i - 1), min(len(self._t), i + 1)), key=lambda k: abs(self._t[k] - t))
        return self._p[j] if abs(self._t[j] - t) <= self.max_age else None
