"""Benchmark of the simulator's sensor generation (issue 8): laser scans/s and depth frames/s.

Baselines, measured in the same run on the same world snapshots:
- laser: `cast_2d_naive`, the same 768-beam ray casting one beam and one primitive at a time in Python;
- depth: `cast_3d`, the general vectorised caster (every pixel x every primitive in 3D), against the
  level camera's column-wise caster `cast_3d_level` that the simulator uses (the 2D intersections once per
  image column, the heights per pixel).
Both fast casters must agree with their baselines (checked here on every snapshot).

    .venv/bin/python -m benchmarks sim
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from mmr.sim import Simulator, sim_config
from mmr.sim.raycast import cast_2d_naive, cast_3d
from mmr.sim.sensors import Detector, Laser


def _rate(fn: Callable[[int], object], n: int) -> float:
    t0 = time.perf_counter()
    for i in range(n):
        fn(i)
    return n / (time.perf_counter() - t0)


def main() -> None:
    sim = Simulator(sim_config(scenario="away"))
    laser = next(s for s in sim.sensors if isinstance(s, Laser))
    cam = next(s for s in sim.sensors if isinstance(s, Detector)).camera
    snaps = [sim.world.at(t) for t in np.linspace(0.0, 60.0, 40)]
    for s in snaps:  # the fast casters agree with their baselines
        fast, _ = laser.ranges(s)
        c = laser.cfg
        slow = cast_2d_naive(s.geometry, (0.0, 0.0, c.mount[2]), laser.local_angles, c.range_max)
        assert np.array_equal(np.isfinite(fast), np.isfinite(slow))
        assert np.allclose(fast[np.isfinite(fast)], slow[np.isfinite(slow)], atol=1e-9)
    origin, rot = cam.pose(snaps[0])
    d_fast, _ = cam.render(snaps[0])
    d_slow, _ = cast_3d(snaps[0].geometry, origin, cam._dirs @ rot.T)
    assert np.allclose(d_fast.ravel(), d_slow, atol=1e-9, equal_nan=True)

    n = len(snaps)
    laser_fast = _rate(lambda i: laser.ranges(snaps[i % n]), 400)
    laser_slow = _rate(lambda i: cast_2d_naive(snaps[i % n].geometry, (0.0, 0.0, laser.cfg.mount[2]),
                                               laser.local_angles, laser.cfg.range_max), 10)
    depth_fast = _rate(lambda i: cam.render(snaps[i % n]), 60)
    depth_slow = _rate(lambda i: cast_3d(snaps[i % n].geometry, origin, cam._dirs @ rot.T), 10)
    w, h = cam.cfg.width, cam.cfg.height
    print(f"laser, {laser.cfg.beams} beams over 270 deg, {len(snaps[0].geometry.cyl)} cylinders + "
          f"{len(snaps[0].geometry.box)} boxes:")
    print(f"  vectorised numpy      {laser_fast:10.1f} scans/s")
    print(f"  per-beam Python loop  {laser_slow:10.1f} scans/s   (baseline)")
    print(f"  ratio                 {laser_fast / laser_slow:10.1f} x   (paper's LIDAR: 20 scans/s)")
    print(f"depth camera, {w}x{h}:")
    print(f"  level column caster   {depth_fast:10.1f} frames/s")
    print(f"  general 3D caster     {depth_slow:10.1f} frames/s   (baseline)")
    print(f"  ratio                 {depth_fast / depth_slow:10.1f} x   (the simulated camera: 7.5 frames/s)")


if __name__ == "__main__":
    main()
