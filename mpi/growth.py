"""The uncertainty growth model f_u (MPI.md 4.1 and section 2): how an object's pose error grows with time.

A growth model gives (a) the increment added to the known pose errors of the older of two objects about
to be compared, and (b) the measure that forgetting compares with theta. Models must be monotone
non-decreasing in `dt`; the integrator relies on it to skip forgetting scans and candidates that cannot
overlap. Write a new model as a subclass of `GrowthModel`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping

from mpi.objects import Vec6


class GrowthModel(ABC):
    """The interface of f_u."""

    @abstractmethod
    def increment(self, type: str, dt: float) -> Vec6:
        """The error added to each known coordinate (metres, radians) of an object of `type` after `dt`
        seconds (dt >= 0)."""

    @abstractmethod
    def forget_measure(self, type: str, dt: float) -> float:
        """f_u(dt) as forgetting sees it, in metres: an object is forgotten when this exceeds theta."""

    def horizon(self, type: str, theta: float) -> float:
        """The largest dt (seconds) with ``forget_measure(type, dt) <= theta`` (inf if none is larger).

        The default finds it by bisection; models with a closed form override it.
        """
        hi = 1.0
        while self.forget_measure(type, hi) <= theta:
            hi *= 2.0
            if hi > 1e12:
                return math.inf
        lo = 0.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if self.forget_measure(type, mid) <= theta:
                lo = mid
            else:
                hi = mid
        return lo

    def position_bound(self, type: str, theta: float) -> float:
        """The largest x, y, z increment an object of `type` can get while it is not forgotten: the
        increment at the forgetting horizon (inf when there is no horizon)."""
        h = self.horizon(type, theta)
        if not math.isfinite(h):
            return math.inf
        return max(self.increment(type, h)[:3])


class LinearGrowth(GrowthModel):
    """f_u(dt) = rate * dt: the paper's worst-case error increment, with rates per object type.

    Args:
        position: m/s added to x, y, z errors, and the rate forgetting uses; default 2.0 (the paper).
        angle: rad/s added to yaw, pitch, roll errors; default 2 pi (the paper).
        per_type: rates for particular types, ``{"chair": (0.1, 0.5)}`` as (position, angle); types not
            listed (and ``unknown``) use the defaults. A chair moves slower than a person.
    """

    def __init__(self, position: float = 2.0, angle: float = 2.0 * math.pi,
                 per_type: Mapping[str, tuple[float, float]] | None = None) -> None:
        for name, value in (("position", position), ("angle", angle)):
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"growth rate {name} must be finite and >= 0, got {value!r}")
        self.default = (float(position), float(angle))
        self.per_type: dict[str, tuple[float, float]] = {}
        for t, rates in (per_type or {}).items():
            pr, ar = (float(r) for r in rates)
            if not (math.isfinite(pr) and math.isfinite(ar)) or pr < 0.0 or ar < 0.0:
                raise ValueError(f"growth rates of type {t!r} must be finite and >= 0, got {rates!r}")
            self.per_type[t] = (pr, ar)

    def rates(self, type: str) -> tuple[float, float]:
        return self.per_type.get(type, self.default)

    def increment(self, type: str, dt: float) -> Vec6:
        pr, ar = self.per_type.get(type, self.default)
        dp = pr * dt
        da = ar * dt
        return (dp, dp, dp, da, da, da)

    def forget_measure(self, type: str, dt: float) -> float:
        return self.per_type.get(type, self.default)[0] * dt

    def horizon(self, type: str, theta: float) -> float:
        pr = self.per_type.get(type, self.default)[0]
        if pr <= 0.0:
            return math.inf
        h = theta / pr
        # rounding: make sure forget_measure(h) <= theta holds exactly
        while pr * h > theta:
            h = math.nextafter(h, 0.0)
        return h

    def position_bound(self, type: str, theta: float) -> float:
        pr = self.per_type.get(type, self.default)[0]
        return 0.0 if pr <= 0.0 else pr * self.horizon(type, theta)

    def __repr__(self) -> str:
        return f"LinearGrowth(position={self.default[0]}, angle={self.default[1]}, per_type={self.per_type})"
