"""Benchmark of the RFID locator (issue 6): locate time per window and accuracy, beside a naive baseline.

Windows are synthesised as the simulator does (read cycles at the config's `inventory_rate_hz`, windows
of `window_s`, a fresh shadowing draw per window) for tags at random positions, in two zones: the paper's
("near": 0.8-2 m, within 35 degrees of the robot's front, where the paper's person stood while the RFID
saw them) and a wide one (0.5-2.5 m, +-75 degrees). The baseline (`baseline.naive_estimate`) takes the
strongest antenna's boresight as the bearing and inverts the path loss for the mean RSSI; both see the same
windows in the same run. Then the shadowing is swept, to show how both degrade with the channel's noise.

    .venv/bin/python -m benchmarks rfid
"""

from __future__ import annotations

import math
import time

import msgspec
import numpy as np

from components.rfid_locator.baseline import naive_estimate
from components.rfid_locator.locator import AntennaWindow, GridConfig, GridLocator, summarise
from components.rfid_locator.model import ReaderModel, default_model, shadowing_offsets, simulate_reads

WINDOW_S = 0.5
ZONES = {"near": ((0.8, 2.0), 0.6), "wide": ((0.5, 2.5), 1.3)}


def windows(model: ReaderModel, rate: float, zone: str, n: int, seed: int
            ) -> list[tuple[np.ndarray, dict[int, AntennaWindow]]]:
    (r0, r1), b = ZONES[zone]
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        r, brg = rng.uniform(r0, r1), rng.uniform(-b, b)
        tag = np.array([r * math.cos(brg), r * math.sin(brg)])
        offsets = shadowing_offsets(model, rng)
        reads = []
        for i in range(max(1, round(WINDOW_S * rate))):
            reads += simulate_reads(tag, model, rng, i / rate, epc="A", offsets_db=offsets)
        if reads:
            out.append((tag, summarise([(x.antenna, x.rssi_dbm) for x in reads])))
    return out


def run(model: ReaderModel, grid: GridConfig, zone: str, n: int, seed: int = 1) -> dict[str, float]:
    loc = GridLocator(model, grid)
    data = windows(model, grid.inventory_rate_hz, zone, n, seed)
    attempts = loc.attempts(WINDOW_S)
    err, cov, t_loc = [], [], []
    for tag, w in data:
        t0 = time.perf_counter()
        est = loc.locate(w, attempts)
        t_loc.append(time.perf_counter() - t0)
        err.append(math.hypot(est.x - tag[0], est.y - tag[1]))
        cov.append(abs(est.x - tag[0]) <= est.x_err and abs(est.y - tag[1]) <= est.y_err)
    base_err, t_base = [], []
    for tag, w in data:
        t0 = time.perf_counter()
        x, y = naive_estimate(w, model)
        t_base.append(time.perf_counter() - t0)
        base_err.append(math.hypot(x - tag[0], y - tag[1]))
    return {"err": float(np.mean(err)), "err_std": float(np.std(err)), "err_median": float(np.median(err)),
            "coverage": float(np.mean(cov)), "base_err": float(np.mean(base_err)),
            "base_err_std": float(np.std(base_err)), "t_ms": 1e3 * float(np.median(t_loc)),
            "t_p95_ms": 1e3 * float(np.percentile(t_loc, 95)), "t_base_ms": 1e3 * float(np.median(t_base)),
            "n": len(data)}


def main() -> None:
    model = default_model()
    grid = GridConfig()
    pl = model.path_loss
    print(f"model: p0 {pl.p0_dbm} dBm, exponent {pl.exponent}, noise {pl.noise_db} dB/read, shadowing "
          f"{pl.shadowing_db} dB/window; {grid.inventory_rate_hz} read cycles/s, windows of {WINDOW_S} s "
          f"({1 / WINDOW_S:.0f} estimates/s per tag; the paper's RFID: 1.4-2.04 fps)")
    print("paper's RFID mean error: 0.44 m (person moving away) and 0.65 m (moving closer)\n")
    print(f"{'zone':6} {'point':5} {'windows':>7} {'mean err m':>11} {'std':>5} {'median':>6} {'cover':>6} "
          f"{'naive err':>9} {'ratio':>6} {'locate ms':>9} {'p95':>5} {'naive ms':>8}")
    for zone in ZONES:
        for point in ("max", "mean"):
            r = run(model, msgspec.structs.replace(grid, point=point), zone, 400)
            print(f"{zone:6} {point:5} {r['n']:7d} {r['err']:11.3f} {r['err_std']:5.2f} "
                  f"{r['err_median']:6.3f} {r['coverage']:6.1%} {r['base_err']:9.3f} "
                  f"{r['err'] / r['base_err']:6.2f} "
                  f"{r['t_ms']:9.2f} {r['t_p95_ms']:5.2f} {r['t_base_ms']:8.4f}")
    print("\nshadowing sweep (near zone, point = max): mean error, locator vs naive, and the boxes' coverage")
    for shadow in (0.0, 1.5, 3.0, 4.5, 6.0):
        m = ReaderModel(model.antennas, msgspec.structs.replace(pl, shadowing_db=shadow))
        r = run(m, grid, "near", 300, seed=2)
        print(f"  shadowing {shadow:3.1f} dB: locator {r['err']:.3f} m, naive {r['base_err']:.3f} m, "
              f"ratio {r['err'] / r['base_err']:.2f}, coverage {r['coverage']:.1%}")


if __name__ == "__main__":
    main()
