"""The simulator as a component: `python -m mmr.sim etc/sim.toml`.

It stands in for the robot's drivers: it publishes, on the simulation clock and paced by `[sim] speed`,
every raw stream the real sensors would (keys under `<robot>/`):

    sensors/laser/<name>              LaserScan        (the LIDAR)
    sensors/rgbd/<name>/detections    Detections2D     (the upstream 2D detector, with the depth image)
    sensors/faceid/<name>             FaceIdResult     (the face-ID device, with its depth image)
    sensors/rfid/<name>               RfidReads        (the RFID reader)
    odom                              Odometry
    sim/ground_truth                  GroundTruth      (for evaluation only)

It starts once every component named in `[sim] wait_for` heartbeats `running` (so that nothing is
lost while they start), after `start_delay`. When the scenario is over it stays up, idle (counter
`sim_finished` = 1), until stopped. MMR_SIM_* environment variables replace `[sim]` keys (see
`mmr.sim.config.ENV_OVERRIDES`).
"""

from __future__ import annotations

import os
import threading
import time

from mmr import messages as m
from mmr.component import Component, Publisher
from mmr.sim.config import SimConfig, apply_env
from mmr.sim.simulator import Simulator


class SimComponent(Component[SimConfig]):
    """The simulated robot: raw sensor data and ground truth from a scenario."""

    config_type = SimConfig

    def prepare(self) -> None:
        self.config = apply_env(self.config, dict(os.environ))
        self.sim = Simulator(self.config)  # loads the scenario: a missing one fails the check

    def setup(self) -> None:
        for note in self.sim.notes:
            self.log.warning("%s", note)
        self.pubs: dict[str, Publisher] = {
            s.key: self.publisher(self.key(*s.key.split("/")), block=True) for s in self.sim.sensors}
        self.count("sim_finished", 0)
        self._running: set[str] = set()
        if self.config.sim.wait_for:
            self.transport.subscriber(self.key("status", "*"), self._on_status)  # type: ignore[union-attr]
        self._halt = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="sim-loop", daemon=True)
        self._thread.start()

    def _publish(self, key: str, msg: m._Message) -> None:
        self.pubs[key].put(msg)

    def _on_status(self, sample: object) -> None:
        try:
            st = m.decode(sample.payload.to_bytes(), m.ComponentStatus)  # type: ignore[attr-defined]
        except m.MessageError:
            return
        if st.state == "running":
            self._running.add(st.component)

    def _wait_for_components(self) -> bool:
        """Waits until every `[sim] wait_for` component heartbeats `running`; False if halted."""
        wanted = set(self.config.sim.wait_for)
        if not wanted:
            return True
        deadline = time.monotonic() + self.config.sim.wait_timeout
        while not wanted <= self._running:
            if time.monotonic() > deadline:
                self.log.warning("starting without %s: not running after %.0f s",
                                 sorted(wanted - self._running), self.config.sim.wait_timeout)
                return True
            if self._halt.wait(0.05):
                return False
        self.log.info("components running: %s", sorted(wanted))
        return not self._halt.wait(0.5)  # a moment for their subscriptions' routes to settle

    def _loop(self) -> None:
        if not self._wait_for_components():
            return
        if self.config.sim.start_delay > 0 and self._halt.wait(self.config.sim.start_delay):
            return
        self.log.info("scenario %s: %.1f s of simulation at speed %s, sensors %s",
                      self.sim.scenario.name, self.sim.duration, self.config.sim.speed,
                      [s.key for s in self.sim.sensors])
        try:
            self.sim.run(self._publish, stop=self._halt)
        except Exception as err:  # no more data will come: say so, stop, exit 1
            self.count("sim_failed")
            self.fail(err, "the simulation")
            return
        if not self._halt.is_set():
            self.count("sim_finished")
            self.log.info("scenario over: %s", self.sim.counts)

    def teardown(self) -> None:
        self._halt.set()
        self._thread.join(5.0)

    def stop(self) -> None:
        halt = getattr(self, "_halt", None)
        if halt is not None:
            halt.set()
        super().stop()
