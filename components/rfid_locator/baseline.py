"""The naive estimate the locator is measured against (benchmark and tests): the bearing of the antenna
with the strongest mean RSSI, and the range that inverts the path loss on boresight for the mean RSSI of
all reads. No pattern, no misses, no error model: what a quick RSSI-threshold tracker would do."""

from __future__ import annotations

import math
from collections.abc import Mapping

from components.rfid_locator.locator import AntennaWindow
from components.rfid_locator.model import ReaderModel


def naive_estimate(window: Mapping[int, AntennaWindow], model: ReaderModel) -> tuple[float, float] | None:
    """(x, y) in the robot frame, or None without reads."""
    seen = {a: w for a, w in window.items() if w.count > 0}
    if not seen:
        return None
    best = model.antenna(max(seen, key=lambda a: seen[a].mean_rssi_dbm))
    total = sum(w.count for w in seen.values())
    mean = sum(w.count * w.mean_rssi_dbm for w in seen.values()) / total
    pl = model.path_loss
    r = pl.d0_m * 10.0 ** ((pl.p0_dbm - mean) / (10.0 * pl.exponent))
    return best.x + r * math.cos(best.yaw), best.y + r * math.sin(best.yaw)
