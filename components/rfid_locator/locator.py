"""Range and bearing of a tag from one window of per-antenna reads: the likelihood over a polar grid.

The likelihood is the forward model's (see `model.py`). In a window each antenna made N inventory
attempts (`inventory_rate_hz` x the window's length, or more if more reads came); k of them reported the
tag with mean RSSI m. Up to a constant,

    log L(cell) = sum_a  log N(m_a; mu_a + s_a, noise_db^2 / k_a)  +  (N_a - k_a) log(1 - P_read(mu_a + s_a))

integrated over each antenna's channel offset s_a ~ N(0, shadowing_db^2 + model_error_db^2), where mu_a
is the model's RSSI at the cell and P_read(mu) = read_probability * P(mu + noise >= sensitivity) the
chance that one attempt reports the tag. The reads' term integrates in closed form, leaving a Gaussian
belief about s_a given the reads; the misses' term is averaged over that belief by Gauss-Hermite
quadrature. An antenna that does not see the tag pushes it out of its beam (less firmly when the
shadowing could explain the silence). With a prior uniform over the floor area (weight r per polar
cell), the estimate is the grid's most probable cell, and each axis' error is the half-width about it
that holds `coverage` of the posterior mass: a tag seen by one antenna only gets a wide error because
its posterior is wide, not by a rule.

The per-cell model terms depend only on the configuration and are computed once.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Annotated, Literal

import msgspec
import numpy as np
from numpy.polynomial.hermite import hermgauss
from scipy.special import log_ndtr, logsumexp

from components.rfid_locator.model import Decibels, ModelError, Reach, ReaderModel, expected_rssi
from mmr.config import invalid_key
from mmr.frames import to_fixed_frame

MAX_CELLS = 1e7  # range x bearing cells: the shipped grid has 35,000


class GridConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """The polar grid about the robot frame's origin, and how the posterior becomes error bars."""

    range_min_m: Reach = 0.2  # metres, nearest cell centre
    range_max_m: Reach = 5.0  # metres, farthest cell centre (beyond the reader's reach)
    range_step_m: Annotated[float, msgspec.Meta(ge=0.001, le=10.0)] = 0.05  # metres between range cells
    # radians between bearing cells (1 degree), over the full circle
    bearing_step: Annotated[float, msgspec.Meta(ge=1e-4, lt=0.5)] = 0.0174533
    coverage: Annotated[float, msgspec.Meta(ge=0.5, lt=1.0)] = 0.95  # posterior mass inside each error bar
    model_error_db: Decibels = 0.5  # dB, model error beyond the channel's shadowing (does not average out)
    # inventory attempts per antenna per second: the reader's read-cycle rate
    inventory_rate_hz: Annotated[float, msgspec.Meta(gt=0.0, le=10_000.0)] = 4.0
    point: Literal["max", "mean"] = "max"  # "max": the most probable cell; "mean": the posterior mean
    # Gauss-Hermite nodes averaging the misses over the channel offset
    quadrature_nodes: Annotated[int, msgspec.Meta(ge=1, le=40)] = 7

    def __post_init__(self) -> None:
        if not (self.range_step_m > 0 and self.bearing_step > 0):
            return  # GridLocator names these (a struct built in code is not validated by the schema)
        n_ranges = (self.range_max_m - self.range_min_m) / self.range_step_m + 1
        cells = n_ranges * 2 * math.pi / self.bearing_step
        if cells > MAX_CELLS:
            raise invalid_key("range_step_m", f"the grid would have {cells:.3g} cells (at most "
                              f"{MAX_CELLS:g}); widen range_step_m or bearing_step")


@dataclass(frozen=True)
class AntennaWindow:
    """One antenna's reads in a window: how many, and their mean RSSI (dBm)."""

    count: int
    mean_rssi_dbm: float


@dataclass(frozen=True)
class Estimate:
    """A tag's position with per-axis errors (half-widths, metres / radians).

    x, y and their errors are in the robot frame; fx, fy and theirs in the fixed frame of the robot pose
    given to `locate` (the same as x, y for the identity pose). Range and bearing are about the robot
    frame's origin.
    """

    x: float
    y: float
    x_err: float
    y_err: float
    fx: float
    fy: float
    fx_err: float
    fy_err: float
    range_m: float
    bearing: float
    range_err: float
    bearing_err: float
    antennas_seen: int
    reads: int


class GridLocator:
    """Locates a tag from one window of reads; build once per configuration, call `locate` per window."""

    def __init__(self, model: ReaderModel, grid: GridConfig) -> None:
        if not (0 < grid.range_min_m < grid.range_max_m) or grid.range_step_m <= 0:
            raise ModelError(f"grid: need 0 < range_min_m < range_max_m and range_step_m > 0, got "
                             f"{grid.range_min_m}, {grid.range_max_m}, {grid.range_step_m}")
        if not 0 < grid.bearing_step < 0.5:
            raise ModelError(f"grid: bearing_step {grid.bearing_step} rad is not in (0, 0.5)")
        if not 0.5 <= grid.coverage < 1.0:
            raise ModelError(f"grid: coverage {grid.coverage} is not in [0.5, 1)")
        if grid.model_error_db < 0 or grid.inventory_rate_hz <= 0:
            raise ModelError("grid: model_error_db must be >= 0 and inventory_rate_hz > 0")
        if not 1 <= grid.quadrature_nodes <= 40:
            raise ModelError(f"grid: quadrature_nodes {grid.quadrature_nodes} is not in [1, 40]")
        if grid.point not in ("max", "mean"):
            raise ModelError(f"grid: point {grid.point!r} is not 'max' or 'mean'")
        self.model = model
        self.grid = grid
        n_r = round((grid.range_max_m - grid.range_min_m) / grid.range_step_m) + 1
        n_b = round(2 * math.pi / grid.bearing_step)
        self.ranges = grid.range_min_m + grid.range_step_m * np.arange(n_r)
        self.bearings = -math.pi + (2 * math.pi / n_b) * (np.arange(n_b) + 0.5)
        r, b = np.meshgrid(self.ranges, self.bearings, indexing="ij")
        self._r, self._b = r.ravel(), b.ravel()
        self.cells = np.stack([self._r * np.cos(self._b), self._r * np.sin(self._b)], axis=-1)
        self._log_prior = np.log(self._r)
        pl = model.path_loss
        self._mu = {a.id: expected_rssi(self.cells, a, model) for a in model.antennas}
        # log P(one attempt misses) as a function of the mean RSSI, tabulated (dBm)
        self._table_mu = np.arange(pl.sensitivity_dbm - 12 * pl.noise_db - 60.0,
                                   pl.sensitivity_dbm + 12 * pl.noise_db + 60.0, 0.02)
        p_read = pl.read_probability * np.exp(log_ndtr((self._table_mu - pl.sensitivity_dbm) / pl.noise_db))
        self._table_log_miss = np.log1p(-np.minimum(p_read, 1.0 - 1e-12))
        self._offset_var = pl.shadowing_db ** 2 + grid.model_error_db ** 2
        nodes, weights = hermgauss(grid.quadrature_nodes)
        self._nodes = nodes * math.sqrt(2.0)
        self._log_weights = np.log(weights / math.sqrt(math.pi))
        self._miss_tables: dict[tuple[float, int], np.ndarray] = {}
        self._half_cell_r = grid.range_step_m / 2
        self._half_cell_b = math.pi / n_b

    def attempts(self, window_s: float) -> int:
        """Inventory attempts per antenna in a window of `window_s` seconds (at least one)."""
        return max(1, round(window_s * self.grid.inventory_rate_hz))

    def log_posterior(self, window: Mapping[int, AntennaWindow], attempts: int) -> np.ndarray:
        """Unnormalised log posterior over the grid's cells for one window."""
        noise_var, offset_var = self.model.path_loss.noise_db ** 2, self._offset_var
        lp = self._log_prior.copy()
        for a in self.model.antennas:
            obs = window.get(a.id)
            k = obs.count if obs is not None else 0
            n = max(attempts, k)
            mu = self._mu[a.id]
            if k > 0:
                resid = obs.mean_rssi_dbm - mu
                lp -= resid ** 2 / (2.0 * (noise_var / k + offset_var))
                # the offset's belief given the reads: N(s_mean, s_var)
                s_var = 1.0 / (1.0 / offset_var + k / noise_var) if offset_var > 0 else 0.0
                s_mean = resid * (s_var * k / noise_var) if offset_var > 0 else 0.0
            else:
                s_var, s_mean = offset_var, 0.0
            if n > k:
                lp += np.interp(mu + s_mean, self._table_mu, self._miss_table(s_var, n - k))
        return lp

    def _miss_table(self, s_var: float, misses: int) -> np.ndarray:
        """log E[(1 - P_read(u + s))^misses] over the table's u, for s ~ N(0, s_var) (cached)."""
        key = (round(s_var, 9), misses)
        table = self._miss_tables.get(key)
        if table is None:
            if s_var <= 0:
                table = misses * self._table_log_miss
            else:
                sd = math.sqrt(s_var)
                u, log_miss = self._table_mu, self._table_log_miss
                terms = [lw + misses * np.interp(u + sd * x, u, log_miss)
                         for x, lw in zip(self._nodes, self._log_weights, strict=True)]
                table = logsumexp(np.stack(terms), axis=0)
            if len(self._miss_tables) > 4096:
                self._miss_tables.clear()
            self._miss_tables[key] = table
        return table

    def locate(self, window: Mapping[int, AntennaWindow], attempts: int,
               robot_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Estimate | None:
        """The estimate for one window, or None when no antenna read the tag.

        Args:
            window: per antenna id, its reads' count and mean RSSI (see `summarise`).
            attempts: inventory attempts per antenna in the window (see `attempts`).
            robot_pose: (x, y, yaw) of the robot in the fixed frame (metres, radians), from odometry;
                the errors in the fixed frame come from the posterior rotated into it.

        Raises:
            ModelError: an antenna id that is not configured.
        """
        for aid in window:
            self.model.antenna(aid)
        reads = sum(w.count for w in window.values())
        if reads == 0:
            return None
        cells, w, keep = self._weights(window, attempts)
        r, b = self._r[keep], self._b[keep]
        if self.grid.point == "max":
            i = int(np.argmax(w))
            x, y = float(cells[i, 0]), float(cells[i, 1])
        else:
            x, y = (float(v) for v in w @ cells)
        rng, brg = math.hypot(x, y), math.atan2(y, x)
        q = self.grid.coverage
        cell_xy = self._half_cell_r + rng * self._half_cell_b
        fx, fy = to_fixed_frame(robot_pose, x, y)
        yaw = robot_pose[2]
        c, s = math.cos(yaw), math.sin(yaw)  # the error box turns with the robot
        dx, dy = cells[:, 0] - x, cells[:, 1] - y
        return Estimate(x=x, y=y,
                        x_err=_half_width(dx, w, q) + cell_xy,
                        y_err=_half_width(dy, w, q) + cell_xy,
                        fx=fx, fy=fy,
                        fx_err=_half_width(c * dx - s * dy, w, q) + cell_xy,
                        fy_err=_half_width(s * dx + c * dy, w, q) + cell_xy,
                        range_m=rng, bearing=brg,
                        range_err=_half_width(r - rng, w, q) + self._half_cell_r,
                        bearing_err=_half_width(_wrap(b - brg), w, q) + self._half_cell_b,
                        antennas_seen=sum(1 for v in window.values() if v.count > 0), reads=reads)

    def posterior(self, window: Mapping[int, AntennaWindow], attempts: int) -> tuple[np.ndarray, np.ndarray]:
        """The cells that carry posterior mass (robot frame, (n, 2)) and their normalised weights."""
        cells, w, _ = self._weights(window, attempts)
        return cells, w

    def _weights(self, window: Mapping[int, AntennaWindow], attempts: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        lp = self.log_posterior(window, attempts)
        w = np.exp(lp - lp.max())
        keep = w > 1e-9
        w = w[keep]
        return self.cells[keep], w / w.sum(), keep


def summarise(reads: Sequence[tuple[int, float]]) -> dict[int, AntennaWindow]:
    """(antenna, rssi_dbm) pairs of one window -> per-antenna count and mean RSSI."""
    by: dict[int, list[float]] = {}
    for antenna, rssi in reads:
        by.setdefault(antenna, []).append(rssi)
    return {a: AntennaWindow(count=len(v), mean_rssi_dbm=float(np.mean(v))) for a, v in by.items()}


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _half_width(d: np.ndarray, w: np.ndarray, q: float) -> float:
    """Smallest e with at least mass q of weights w where |d| <= e."""
    ad = np.abs(d)
    order = np.argsort(ad)
    cum = np.cumsum(w[order])
    i = min(int(np.searchsorted(cum, q)), len(cum) - 1)
    return float(ad[order[i]])
