"""Fitting the path-loss model to reads of a tag at known positions (`mmr rfid calibrate CSV`).

The CSV has a header row and one row per read:

    x_m,y_m,antenna,rssi_dbm[,epc][,t]
    1.000,0.000,1,-52.5,E2801160600002084E6A4C11,0.00

`x_m, y_m`: the tag's position in the robot frame (metres, x forward, y left) when it was read;
`antenna`: the reader's antenna port (one of the configured antennas, whose poses are taken as known);
`rssi_dbm`: the read's RSSI; `epc` and `t` (seconds) are optional and only reported. Place the tag at
a few dozen positions spread over the antennas' beams and ranges (say 0.5-3 m, -80..80 degrees) and
record some seconds at each: the rows of one (position, antenna) form a group.

`noise_db` is the pooled spread of reads within a group. The fit (scipy's least_squares) estimates
`p0_dbm` and `exponent` (and, with `fit_beam_width`, one beam width for all antennas) from the groups'
mean RSSI, weighted by each mean's variance noise^2/k + shadowing^2, where `shadowing_db` is the spread
of the groups' mean residuals beyond what the noise explains (so the standard errors account for the
shadowing that reads of one position share). Reads are censored by the reader's sensitivity (weak
attempts never arrive), so groups close to the sensitivity bias the fit upwards: the report counts how
many reads lie within 3 dB of it.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import msgspec
import numpy as np
from scipy.optimize import least_squares

from components.rfid_locator.csvfile import csv_rows
from components.rfid_locator.model import (
    PathLossConfig,
    ReaderModel,
    expected_rssi,
    shadowing_offsets,
    simulate_reads,
)
from components.rfid_locator.settings import WindowConfig

COLUMNS = ("x_m", "y_m", "antenna", "rssi_dbm")


class CalibrationError(ValueError):
    """A calibration CSV that cannot be used (the message names the file, the row and the column)."""


@dataclass
class CalibrationData:
    xy: np.ndarray  # (n, 2) metres, robot frame
    antenna: np.ndarray  # (n,) int
    rssi: np.ndarray  # (n,) dBm


@dataclass
class CalibrationReport:
    """The fit: parameters with standard errors, residuals, and what the data covered."""

    path_loss: PathLossConfig
    p0_se: float
    exponent_se: float
    beam_width: float | None
    beam_width_se: float | None
    reads: int
    groups: int
    rms_db: float
    per_antenna_bias_db: dict[int, float]
    range_m: tuple[float, float]
    bearing_deg: tuple[float, float]
    near_sensitivity: int
    warnings: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        out = {
            "path_loss": msgspec.to_builtins(self.path_loss),
            "standard_errors": {"p0_dbm": self.p0_se, "exponent": self.exponent_se},
            "reads": self.reads, "groups": self.groups, "rms_db": self.rms_db,
            "per_antenna_bias_db": {str(k): v for k, v in self.per_antenna_bias_db.items()},
            "range_m": list(self.range_m), "bearing_deg": list(self.bearing_deg),
            "near_sensitivity": self.near_sensitivity, "warnings": self.warnings,
        }
        if self.beam_width is not None:
            out["beam_width"] = self.beam_width
            out["standard_errors"]["beam_width"] = self.beam_width_se
        return out


def read_csv(path: str | Path, antenna_ids: Sequence[int],
             window: WindowConfig | None = None) -> CalibrationData:
    """Reads and validates a calibration CSV; an RSSI outside `window`'s bounds (the locator's
    `[window]`, default its defaults) is an error, as the locator would reject the read.

    Raises:
        CalibrationError: a missing file or column, a value that is not a finite number, an unknown
            antenna, or no rows; the message names the file, the line and the column.
    """
    path = Path(path)
    rows = csv_rows(path, COLUMNS, CalibrationError, f"{', '.join(COLUMNS)}[, epc][, t]")
    xy, ant, rssi = [], [], []
    known = set(antenna_ids)
    bounds = window or WindowConfig()
    for line, row in enumerate(rows, start=2):
        values = {}
        for c in COLUMNS:
            raw = (row.get(c) or "").strip()
            try:
                values[c] = float(raw)
            except ValueError:
                raise CalibrationError(f"{path}:{line}: column {c!r}: {raw!r} is not a number") from None
            if not math.isfinite(values[c]):
                raise CalibrationError(f"{path}:{line}: column {c!r}: {raw!r} is not finite")
        a = values["antenna"]
        if a != int(a) or int(a) not in known:
            raise CalibrationError(f"{path}:{line}: antenna {row['antenna']!r} is not a configured antenna "
                                   f"{sorted(known)}")
        if not bounds.rssi_min_dbm <= values["rssi_dbm"] <= bounds.rssi_max_dbm:
            raise CalibrationError(f"{path}:{line}: column 'rssi_dbm': {row['rssi_dbm']!r} dBm is outside "
                                   f"[{bounds.rssi_min_dbm:g}, {bounds.rssi_max_dbm:g}] ([window])")
        xy.append((values["x_m"], values["y_m"]))
        ant.append(int(a))
        rssi.append(values["rssi_dbm"])
    if not rssi:
        raise CalibrationError(f"{path}: no reads (only a header)")
    return CalibrationData(xy=np.array(xy, dtype=float), antenna=np.array(ant), rssi=np.array(rssi))


def fit(data: CalibrationData, model: ReaderModel, *, fit_beam_width: bool = False) -> CalibrationReport:
    """Fits p0_dbm, exponent (and the beam width) to `data`; noise and shadowing from the residuals.

    `model` gives the antennas' poses, the reference distance, the pattern's floor and the sensitivity,
    which are kept; its p0 and exponent are the starting point.

    Raises:
        CalibrationError: too few groups, or positions that cannot separate the parameters.
    """
    keys = [(round(x, 3), round(y, 3), a) for (x, y), a in zip(data.xy, data.antenna, strict=True)]
    group_ids = {k: i for i, k in enumerate(dict.fromkeys(keys))}
    g = np.array([group_ids[k] for k in keys])
    n_groups = len(group_ids)
    n_params = 3 if fit_beam_width else 2
    if n_groups < n_params + 2:
        raise CalibrationError(f"calibration: {n_groups} (position, antenna) groups; need at least "
                               f"{n_params + 2} to fit {n_params} parameters and the noise")
    d = np.hypot(data.xy[:, 0] - 0, data.xy[:, 1] - 0)
    if np.ptp(np.log10(np.maximum(d, 1e-3))) < 0.1:
        raise CalibrationError("calibration: all positions are at about the same range; the exponent "
                               "cannot be told from the reference power (spread them over 0.5-3 m)")
    pl0 = model.path_loss
    antennas = model.antennas

    def predict(theta: np.ndarray) -> np.ndarray:
        pl = msgspec.structs.replace(pl0, p0_dbm=float(theta[0]), exponent=float(theta[1]))
        ants = antennas
        if fit_beam_width:
            ants = [msgspec.structs.replace(a, beam_width=float(theta[2])) for a in antennas]
        m = ReaderModel(ants, pl)
        out = np.empty(len(data.rssi))
        for a in m.antennas:
            sel = data.antenna == a.id
            if sel.any():
                out[sel] = expected_rssi(data.xy[sel], a, m)
        return out

    x0 = [pl0.p0_dbm, pl0.exponent] + ([antennas[0].beam_width] if fit_beam_width else [])
    lower = [-120.0, 0.5] + ([0.3] if fit_beam_width else [])
    upper = [0.0, 6.0] + ([math.pi * 1.9] if fit_beam_width else [])
    counts = np.bincount(g, minlength=n_groups)
    first = np.zeros(n_groups, dtype=int)
    first[g[::-1]] = np.arange(len(g))[::-1]  # a row of each group: the group's position and antenna
    group_mean = np.bincount(g, weights=data.rssi, minlength=n_groups) / counts
    # the spread of reads within a group is the per-read noise, whatever the parameters
    within = data.rssi - group_mean[g]
    dof_within = len(data.rssi) - n_groups
    warnings: list[str] = []
    if dof_within > 0:
        noise = math.sqrt(float(within @ within) / dof_within)
    else:
        noise = 0.0
        warnings.append("one read per group: noise_db and shadowing_db cannot be told apart")

    def group_resid(theta: np.ndarray) -> np.ndarray:
        return group_mean - predict(theta)[first]

    # stage 1: unweighted group means; stage 2: weighted by each mean's variance, noise^2/k + shadow^2
    sol = least_squares(group_resid, x0, bounds=(lower, upper), x_scale="jac")
    shadow = _shadowing(sol.fun, counts, noise, n_params)
    weights = 1.0 / np.sqrt(noise ** 2 / counts + max(shadow, 0.1) ** 2)
    sol = least_squares(lambda th: group_resid(th) * weights, sol.x, bounds=(lower, upper), x_scale="jac")
    resid_g = sol.fun / weights
    shadow = _shadowing(resid_g, counts, noise, n_params)
    if dof_within <= 0:
        shadow, noise = 0.0, math.sqrt(float(resid_g @ resid_g) / max(1, n_groups - n_params))
    chi2 = float(sol.fun @ sol.fun) / max(1, n_groups - n_params)
    try:
        se = np.sqrt(np.diag(np.linalg.inv(sol.jac.T @ sol.jac)) * max(chi2, 1.0))
    except np.linalg.LinAlgError:
        raise CalibrationError("calibration: the positions do not determine the parameters "
                               "(singular fit); spread them over ranges and bearings") from None
    resid = data.rssi - predict(sol.x)
    fitted = msgspec.structs.replace(
        pl0, p0_dbm=round(float(sol.x[0]), 3), exponent=round(float(sol.x[1]), 4),
        noise_db=round(max(noise, 0.01), 3), shadowing_db=round(shadow, 3))
    near = int(np.sum(data.rssi < pl0.sensitivity_dbm + 3.0))
    if near > 0.2 * len(data.rssi):
        warnings.append(f"{near} of {len(data.rssi)} reads lie within 3 dB of the sensitivity "
                        f"({pl0.sensitivity_dbm} dBm): censoring biases p0 up and the exponent down")
    bearings = np.degrees(np.arctan2(data.xy[:, 1], data.xy[:, 0]))
    bias = {int(a): float(np.mean(resid[data.antenna == a])) for a in np.unique(data.antenna)}
    return CalibrationReport(
        path_loss=fitted, p0_se=float(se[0]), exponent_se=float(se[1]),
        beam_width=float(sol.x[2]) if fit_beam_width else None,
        beam_width_se=float(se[2]) if fit_beam_width else None,
        reads=len(resid), groups=n_groups, rms_db=math.sqrt(float(resid @ resid) / len(resid)),
        per_antenna_bias_db=bias, range_m=(float(d.min()), float(d.max())),
        bearing_deg=(float(bearings.min()), float(bearings.max())), near_sensitivity=near, warnings=warnings)


def synthesise(model: ReaderModel, rng: np.random.Generator, *,
               ranges: Sequence[float] = (0.6, 1.0, 1.5, 2.0, 2.5),
               bearings_deg: Sequence[float] = (-75, -50, -25, 0, 25, 50, 75), attempts: int = 12,
               epc: str = "E2801160600002084E6A4C11") -> list[dict[str, str]]:
    """Rows of a calibration CSV from the forward model (a tag held at each position for `attempts`
    read cycles, a fresh shadowing draw per position): the example data and the tests' fixture."""
    rows = []
    t = 0.0
    for r in ranges:
        for b in bearings_deg:
            xy = np.array([r * math.cos(math.radians(b)), r * math.sin(math.radians(b))])
            offsets = shadowing_offsets(model, rng)
            for _ in range(attempts):
                for read in simulate_reads(xy, model, rng, t, epc=epc, offsets_db=offsets):
                    rows.append({"x_m": f"{xy[0]:.3f}", "y_m": f"{xy[1]:.3f}", "antenna": str(read.antenna),
                                 "rssi_dbm": f"{read.rssi_dbm:.2f}", "epc": epc, "t": f"{t:.2f}"})
                t += 0.25
    return rows


def write_csv(rows: list[dict[str, str]], path: str | Path) -> None:
    with Path(path).open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=[*COLUMNS, "epc", "t"])
        w.writeheader()
        w.writerows(rows)


def _shadowing(resid_g: np.ndarray, counts: np.ndarray, noise: float, n_params: int) -> float:
    """The std of the groups' offsets: their mean residuals' spread beyond the reads' noise."""
    between = float(resid_g @ resid_g) / max(1, len(resid_g) - n_params)
    return math.sqrt(max(0.0, between - noise ** 2 * float(np.mean(1.0 / counts))))
