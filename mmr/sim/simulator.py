"""The simulation loop: every sensor fires at its own rate on the simulation clock, in time order.

`Simulator.events()` yields `(t, key, message)` for the whole run without any transport or pacing (tests,
the benchmark, offline generation); `Simulator.run(publish, ...)` paces the same sequence against the wall
clock (`speed` simulation seconds per wall second; 0 = as fast as possible) and hands each message to
`publish(key, message)`. Keys are relative to `<robot>/`.
"""

from __future__ import annotations

import heapq
import threading
import time
from collections.abc import Callable, Iterator

from mmr import messages as m
from mmr.sim.config import SimConfig
from mmr.sim.scenario import Scenario, load_scenario
from mmr.sim.sensors import build_sensors
from mmr.sim.world import World


class Simulator:
    def __init__(self, cfg: SimConfig, scenario: Scenario | None = None) -> None:
        self.cfg = cfg
        self.scenario = scenario if scenario is not None else load_scenario(cfg.sim.scenario)
        self.world = World(self.scenario)
        self.sensors, self.notes = build_sensors(cfg, self.world, self.scenario.seed)
        self.duration = cfg.sim.duration if cfg.sim.duration > 0 else self.scenario.duration
        self.counts: dict[str, int] = {s.key: 0 for s in self.sensors}

    def events(self, duration: float | None = None) -> Iterator[tuple[float, str, m._Message]]:
        end = self.duration if duration is None else duration
        heap: list[tuple[float, int, int]] = []
        for i, s in enumerate(self.sensors):
            if s.rate > 0:
                # a small distinct phase per sensor, so that no two fire at exactly the same instant
                heapq.heappush(heap, ((0.0037 * (i + 1)) % (1.0 / s.rate), i, 0))
        while heap:
            t, i, k = heapq.heappop(heap)
            if t > end:
                continue
            s = self.sensors[i]
            heapq.heappush(heap, (t - k / s.rate + (k + 1) / s.rate, i, k + 1))
            msg = s.measure(self.world.at(t))
            if msg is not None:
                self.counts[s.key] += 1
                yield t, s.key, msg

    def run(self, publish: Callable[[str, m._Message], None], speed: float | None = None,
            stop: threading.Event | None = None, duration: float | None = None,
            progress: Callable[[float], None] | None = None) -> None:
        """Publishes every message at its simulation time, paced by `speed` (default: the config's)."""
        speed = self.cfg.sim.speed if speed is None else speed
        stop = stop or threading.Event()
        start = time.monotonic()
        for t, key, msg in self.events(duration):
            if stop.is_set():
                return
            if speed > 0:
                wait = start + t / speed - time.monotonic()
                if wait > 0 and stop.wait(wait):
                    return
            publish(key, msg)
            if progress is not None:
                progress(t)


__all__ = ["Simulator"]
