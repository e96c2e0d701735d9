"""Algorithm 1 of the paper: confidence fusion of a label (used for `id` and for `type` alike)."""

from __future__ import annotations

from mpi.objects import UNKNOWN


def fuse_label(v1: str, c1: float, v2: str, c2: float) -> tuple[str, float] | None:
    """Fuses label `v1` (confidence `c1`, the candidate's) with `v2` (`c2`, the input's).

    - same known value: that value, with the higher confidence;
    - one unknown: the known one with its confidence (both unknown: ``UNKNOWN``, 0.0);
    - different known values: if ``c1 + c2 <= 1.0`` (both unsure) the one with the higher confidence,
      otherwise they cannot fuse.

    On equal confidences the candidate's value is kept (MPI.md 4.2, [decision]: stability).

    Returns:
        (value, confidence), or None when the labels cannot fuse.
    """
    if v1 == v2:
        return (v1, c1) if c1 >= c2 else (v2, c2)
    if v1 == UNKNOWN:
        return v2, c2
    if v2 == UNKNOWN:
        return v1, c1
    if c1 + c2 <= 1.0:
        return (v1, c1) if c1 >= c2 else (v2, c2)
    return None
