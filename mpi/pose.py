"""Algorithm 2 of the paper: pose fusion of two boxes p +- p_err, coordinate by coordinate."""

from __future__ import annotations

import math

from mpi.objects import Vec6

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_remainder = math.remainder


def fuse_pose(p1: Vec6, e1: Vec6, p2: Vec6, e2: Vec6, require_position: bool = True
              ) -> tuple[Vec6, Vec6, float] | None:
    """Fuses pose `p1 +- e1` (the candidate's, errors already grown) with `p2 +- e2` (the input's).

    Per coordinate k, when both are known (error >= 0): with ``d = p2 - p1`` (wrapped to (-pi, pi] for
    the angles yaw, pitch, roll) and ``e = e1 + e2`` the boxes overlap iff ``|d| <= e``; then
    ``p = p1 + d * e1 / e`` (wrapped for angles) and ``err = min(e1 - |d e1 / e|, e2 - |d e2 / e|)``,
    clamped at 0 against rounding. If ``e == 0`` (so ``d == 0``): ``p = p1``, ``err = 0``. For angles with
    ``e >= pi`` the arcs always overlap, which the test above gives since ``|d| <= pi``. When only one is
    known its value and error are taken; neither known gives ``err = -1`` (and `p1`'s value).

    Args:
        require_position: MPI.md 4.4 [decision]: when True (default) the poses do not fuse unless at
            least one of x, y, z is known in both; False is the paper's literal reading.

    Returns:
        (pose, pose_err, normalised distance ``sum_k (d_k / e_k)^2`` over coordinates known in both),
        or None when some coordinate known in both does not overlap.
    """
    p: list[float] = [0.0] * 6
    err: list[float] = [0.0] * 6
    dist = 0.0
    common_position = False
    for k in range(6):
        a = e1[k]
        b = e2[k]
        if a >= 0.0 and b >= 0.0:
            x1 = p1[k]
            d = p2[k] - x1
            if k >= 3:
                d = _remainder(d, _TWO_PI)
                if d <= -_PI:
                    d = _PI
            e = a + b
            if d > e or -d > e:
                return None
            if k < 3:
                common_position = True
            if e == 0.0:
                p[k] = x1
                err[k] = 0.0
                continue
            u = d * a / e
            v = x1 + u
            if k >= 3:
                v = _remainder(v, _TWO_PI)
                if v <= -_PI:
                    v = _PI
            p[k] = v
            w = d * b / e
            r = min(a - abs(u), b - abs(w))
            err[k] = r if r > 0.0 else 0.0
            dist += (d / e) ** 2
        elif a >= 0.0:
            p[k] = p1[k]
            err[k] = a
        elif b >= 0.0:
            p[k] = p2[k]
            err[k] = b
        else:
            p[k] = p1[k]
            err[k] = -1.0
    if require_position and not common_position:
        return None
    return tuple(p), tuple(err), dist  # type: ignore[return-value]
