"""The simulated RFID reader: per-antenna RSSI of each person's tag, from the rfid_locator's own forward
model (`components.rfid_locator.model`), so that the simulator and the locator agree on the physics.

The tag sits on the person's chest (`chest_offset` metres ahead of the body's centre along its heading).
Beyond `max_range` from the robot the reader reads nothing (a body-worn tag's practical read range; the
paper's RFID only saw the person near the robot). Each antenna's slow shadowing offset is redrawn every
`1 / shadowing_rate` seconds.
"""

from __future__ import annotations

import math

import numpy as np

from components.rfid_locator import model as rfid_model
from mmr import messages as m
from mmr.sim.config import RfidConfig
from mmr.sim.world import Snapshot, World


class RfidReader:
    chest_offset = 0.15  # metres
    shadowing_rate = 1.0  # redraws per second

    def __init__(self, cfg: RfidConfig, world: World, rng: np.random.Generator) -> None:
        self.cfg, self.world, self.rng = cfg, world, rng
        self.name, self.key, self.rate = "rfid", f"sensors/rfid/{cfg.name}", cfg.rate
        self.model = rfid_model.default_model()
        people = [i for i, o in enumerate(world.objects) if o.type == "person"]
        self.tags = {i: p.rfid_epc for i, p in zip(people, world.scenario.people, strict=True) if p.rfid_epc}
        self._offsets: dict[int, dict[int, float]] = {}
        self._offsets_t = -math.inf
        self.seq = 0

    def measure(self, snap: Snapshot) -> m.RfidReads | None:
        if snap.t - self._offsets_t >= 1.0 / self.shadowing_rate:
            self._offsets = {i: rfid_model.shadowing_offsets(self.model, self.rng) for i in self.tags}
            self._offsets_t = snap.t
        reads: list[m.RfidRead] = []
        for idx, epc in self.tags.items():
            st = snap.people[idx]
            tx = st.x + self.chest_offset * math.cos(st.heading)
            ty = st.y + self.chest_offset * math.sin(st.heading)
            xy = rfid_model.robot_from_world([tx, ty], snap.robot)
            if math.hypot(float(xy[0]), float(xy[1])) > self.cfg.max_range:
                continue
            reads += rfid_model.simulate_reads(xy, self.model, self.rng, snap.t, epc=epc,
                                               offsets_db=self._offsets[idx])
        if not reads:
            return None
        self.seq += 1
        header = m.Header(stamp=snap.t, frame_id=self.cfg.frame_id, seq=self.seq)
        return m.RfidReads(header=header, reads=reads)
