"""The robot's recent poses from odometry, looked up at a measurement's perception time.

Every object generator turns sensor-frame measurements into the fused frame with the robot's pose at
the time the sensor perceived them, not at the time the data arrived: the poses are kept for a few
seconds and looked up by time. One class for all generators, so they agree on what a usable pose is.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable

from mmr.component import Rejected
from mmr.config import LARGEST
from mmr.frames import Pose2
from mmr.messages import Odometry


class OdometryError(Rejected):
    """Odometry that cannot be used; `reason` is the short name it is counted under."""


class PoseHistory:
    """Time-ordered poses (t, x, y, yaw) of one fixed frame; the newest `horizon` seconds are kept.

    A pose older than the newest one is out of order and rejected, unless it is older by more than the
    whole horizon: then the clock has restarted (a replay from its beginning, a driver restart), or the
    newest pose was stamped in a far future by mistake, and either way the history is cleared and starts
    again from this pose (`on_reset` is told, so that the owner counts it). Without that, one corrupt
    stamp would reject every later pose.

    Args:
        frame: the fixed frame odometry must be expressed in (messages in another frame are rejected).
        max_age: seconds; a pose farther than this from the asked time is not used.
        horizon: seconds of history kept.
        on_reset: called at each clock reset (the owners count `odom_clock_resets`).
    """

    def __init__(self, frame: str, max_age: float, horizon: float = 10.0,
                 on_reset: Callable[[], None] | None = None) -> None:
        self.frame, self.max_age, self.horizon = frame, max_age, horizon
        self.on_reset = on_reset
        self._t: list[float] = []
        self._p: list[Pose2] = []

    def add(self, odom: Odometry) -> None:
        """Raises OdometryError for another frame, a non-finite or absurd value or time going backwards
        (by less than the horizon; farther back, the history restarts)."""
        t = odom.header.stamp
        if not all(math.isfinite(v) for v in (t, odom.x, odom.y, odom.yaw)):
            raise OdometryError("odom_not_finite", f"odometry at t={t}: a non-finite value")
        if max(abs(odom.x), abs(odom.y)) > LARGEST:
            raise OdometryError("odom_not_finite", f"odometry at t={t}: ({odom.x}, {odom.y}) beyond any map")
        if odom.header.frame_id != self.frame:
            raise OdometryError(
                "odom_wrong_frame", f"odometry in frame {odom.header.frame_id!r}, expected {self.frame!r}"
            )
        if self._t and t < self._t[-1]:
            if t >= self._t[-1] - self.horizon:
                raise OdometryError("odom_time_backwards", f"odometry at t={t} after t={self._t[-1]}")
            self._t.clear()
            self._p.clear()
            if self.on_reset is not None:
                self.on_reset()
        self._t.append(t)
        self._p.append((odom.x, odom.y, odom.yaw))
        cut = bisect.bisect_left(self._t, t - self.horizon)
        if cut:
            del self._t[:cut], self._p[:cut]

    @property
    def empty(self) -> bool:
        return not self._t

    @property
    def latest_t(self) -> float:
        """The stamp of the newest pose (-inf before the first)."""
        return self._t[-1] if self._t else -math.inf

    def at(self, t: float) -> Pose2 | None:
        """The pose at t: interpolated between the poses around it (when they are at most 2 max_age
        apart), or the nearest one within max_age; None when there is none that near."""
        if not self._t:
            return None
        i = bisect.bisect_left(self._t, t)
        if i < len(self._t) and self._t[i] == t:
            return self._p[i]
        if 0 < i < len(self._t):
            t0, t1 = self._t[i - 1], self._t[i]
            if t1 - t0 <= 2 * self.max_age:
                a = (t - t0) / (t1 - t0)
                (x0, y0, w0), (x1, y1, w1) = self._p[i - 1], self._p[i]
                w = w0 + a * math.remainder(w1 - w0, 2 * math.pi)
                return x0 + a * (x1 - x0), y0 + a * (y1 - y0), math.remainder(w, 2 * math.pi)
        j = min(range(max(0, i - 1), min(len(self._t), i + 1)), key=lambda k: abs(self._t[k] - t))
        return self._p[j] if abs(self._t[j] - t) <= self.max_age else None

    def latest_at(self, t: float, max_age: float | None = None) -> Pose2 | None:
        """The latest pose at or before t, if it is at most max_age (default self.max_age) older."""
        i = bisect.bisect_right(self._t, t) - 1
        if i < 0 or t - self._t[i] > (self.max_age if max_age is None else max_age):
            return None
        return self._p[i]
