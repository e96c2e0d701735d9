"""How each source's position errors are made, and what that leaves for fusion to gain.

The paper's tables give each source's mean error. Whether fusing the sources can beat the best of them
depends on more than those means: on whether a source's error is fast noise (which averaging removes) or
slow wander and bias (which it does not), and on whether two sources err together (the laser and the
camera both see the same legs shift). This module measures both on a scored run, and bounds what any
fusion could reach at one source's output times from its own and another source's simultaneous
errors: the best fixed weighting of the pair, found with the ground truth, which no real fusion knows.

`mmr experiment paper ... --error-structure` prints it and adds it to the JSON (`"error_structure"`).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from mmr.experiment.evaluate import FUSED, Evaluation, GroundTruthTracks, Output

# seconds: the centred windows over which a source's errors are averaged; what is left after averaging
# is the slow part of the error (wander, bias), which a fusion over that window cannot remove
SMOOTHING_WINDOWS = (0.25, 1.0, 2.0)
# weights tried for the pair bound, 0 (the partner alone) to 1 (the source alone)
PAIR_WEIGHTS = np.linspace(0.0, 1.0, 101)
MIN_OUTPUTS = 10  # a source with fewer attributed outputs is left out (its statistics mean nothing)


def error_vectors(outputs: Iterable[Output], gt: GroundTruthTracks, index: int) -> np.ndarray:
    """(n, 3) rows of t, x error, y error of `outputs` against ground-truth object `index`, by time."""
    rows = []
    for o in outputs:
        x, y = gt.at(o.t)[index]
        rows.append((o.t, o.x - x, o.y - y))
    if not rows:
        return np.zeros((0, 3))
    e = np.array(rows, dtype=float)
    return e[np.argsort(e[:, 0], kind="stable")]


def smoothed(e: np.ndarray, window: float) -> np.ndarray:
    """(n, 2) errors averaged over the centred `window` (seconds) of the same source's outputs."""
    t = e[:, 0]
    lo = np.searchsorted(t, t - window / 2, side="left")
    hi = np.searchsorted(t, t + window / 2, side="right")
    csum = np.vstack([np.zeros((1, 2)), np.cumsum(e[:, 1:], axis=0)])
    return (csum[hi] - csum[lo]) / (hi - lo)[:, None]


def partner_at(e: np.ndarray, partner: np.ndarray) -> np.ndarray:
    """(n, 2) the partner's errors interpolated in time at `e`'s output times (clamped at its ends)."""
    return np.column_stack([np.interp(e[:, 0], partner[:, 0], partner[:, k]) for k in (1, 2)])


def pair_bound(e: np.ndarray, partner: np.ndarray) -> dict[str, float]:
    """The best fixed weighting ``w e + (1 - w) partner`` at `e`'s output times: its weight and the mean
    error it reaches, with the error correlation of the pair per axis."""
    p = partner_at(e, partner)
    own = e[:, 1:]
    means = [float(np.hypot(*(w * own + (1.0 - w) * p).T).mean()) for w in PAIR_WEIGHTS]
    k = int(np.argmin(means))
    corr = [float(np.corrcoef(own[:, a], p[:, a])[0, 1]) if own[:, a].std() > 0 and p[:, a].std() > 0
            else 0.0 for a in (0, 1)]
    return {"weight": round(float(PAIR_WEIGHTS[k]), 2), "err_mean": round(means[k], 4),
            "corr_x": round(corr[0], 3), "corr_y": round(corr[1], 3)}


def source_structure(e: np.ndarray) -> dict[str, object]:
    """One source's error: mean, bias, spread and what remains after each smoothing window."""
    err = np.hypot(e[:, 1], e[:, 2])
    after = {f"{w:g}": round(float(np.hypot(*smoothed(e, w).T).mean()), 4) for w in SMOOTHING_WINDOWS}
    return {"outputs": len(e), "err_mean": round(float(err.mean()), 4),
            "bias": [round(float(e[:, 1].mean()), 4), round(float(e[:, 2].mean()), 4)],
            "std": [round(float(e[:, 1].std()), 4), round(float(e[:, 2].std()), 4)],
            "err_mean_after_averaging": after}


def error_structure(ev: Evaluation, row: str = "person") -> dict[str, object]:
    """Each source's error structure for one row of the tables, and for every pair of sensors the
    pair bound at the first one's output times. Sources with fewer than MIN_OUTPUTS outputs are left out.
    """
    gt: GroundTruthTracks = ev.series["gt"]  # type: ignore[assignment]
    tracked: dict[str, str] = ev.series["tracked"]  # type: ignore[assignment]
    if row not in tracked:
        raise ValueError(f"no row {row!r} in this run (rows: {', '.join(tracked)})")
    index = gt.index(tracked[row])
    outs = [o for o, _d in ev.series["errors"].get(row, [])]  # type: ignore[union-attr]
    names = list(dict.fromkeys(o.source for o in outs))
    errors = {c: error_vectors((o for o in outs if o.source == c), gt, index) for c in names}
    errors = {c: e for c, e in errors.items() if len(e) >= MIN_OUTPUTS}
    sensors = [c for c in errors if c != FUSED]
    pairs = {f"{a}+{b}": pair_bound(errors[a], errors[b]) for a in sensors for b in sensors if a != b}
    return {"row": row, "sources": {c: source_structure(e) for c, e in errors.items()}, "pairs": pairs}
