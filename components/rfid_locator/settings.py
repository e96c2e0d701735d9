"""The locator's configuration (`etc/rfid_locator.toml`), declared once with units and defaults.

Beside the runtime's `[component]` and `[transport]` (see `mmr.config`):

    [reader]      the reader's name (its stream `<robot>/sensors/rfid/<name>`) and its antennas
    [path_loss]   the forward model's parameters (`mmr rfid calibrate` fits them)
    [grid]        the likelihood grid and the error bars
    [window]      how reads are grouped and which are rejected
    [output]      the objects: frame, confidences, tag height, odometry use
    [people]      EPC -> person id
"""

from __future__ import annotations

import msgspec

from components.rfid_locator.locator import GridConfig
from components.rfid_locator.model import AntennaConfig, PathLossConfig, default_antennas
from mmr.config import ComponentConfig, KeySegment, NonNegative, invalid_key


def normalise_epc(epc: str) -> str:
    """EPCs compare as upper-case hex without separators ("e200-3412 ab" -> "E2003412AB")."""
    return "".join(epc.split()).replace("-", "").replace(":", "").upper()


def is_hex_epc(epc: str) -> bool:
    """A normalised EPC that a read can carry: hexadecimal digits, at least one."""
    return bool(epc) and all(c in "0123456789ABCDEF" for c in epc)


class ReaderConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """The reader: its name and its antennas' ports and poses in the robot frame."""

    name: str = "reader"  # the reader's name: reads arrive on `<robot>/sensors/rfid/<name>`
    antennas: list[AntennaConfig] = msgspec.field(default_factory=default_antennas)


class WindowConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """How reads of one tag are grouped into windows, and the bounds a read must respect."""

    window_s: float = 0.5  # seconds of one tag's reads per estimate (the paper's RFID: 1.4-2 per second)
    min_reads: int = 2  # a window with fewer reads gives no estimate (counted as "too_few_reads")
    rssi_min_dbm: float = -120.0  # dBm, reads below are rejected as "rssi_out_of_range"
    rssi_max_dbm: float = 0.0  # dBm, reads above are rejected (a passive tag's backscatter is weak)
    max_clock_skew_s: float = 2.0  # seconds, a read stamped farther than this from its message is rejected
    close_delay_s: float = 1.0  # seconds: odometry this long past a window's end closes it; reads of a
    #                             closed window that arrive later are rejected as "late_read"
    idle_flush_s: float = 2.0  # wall-clock seconds without any input after which open windows are closed
    # seconds: a reads message stamped this long before the newest one means that the clock restarted (a
    # replay, a reader restart) or that the newest stamp was wrong: the open windows are dropped and
    # reading starts again ("clock_resets"); nearer, it is out of order ("time_backwards")
    clock_reset_s: NonNegative = 10.0


class OutputConfig(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """The objects the locator publishes."""

    generator: KeySegment = "rfid"  # objects go to `<robot>/objects/<generator>` with source = generator
    frame: str = "world"  # the fixed frame of the objects; odometry must be in it
    type: str = "person"  # a tag is worn by a person
    c_id: float = 1.0  # confidence of the id of a known EPC (the paper: 1.0)
    c_type: float = 1.0  # confidence of the type (the paper: 1.0)
    tag_height_m: float = -1.0  # metres above the floor the tag is worn at; < 0: z unknown (error -1)
    tag_height_err_m: float = 0.3  # metres, the z error when tag_height_m is given
    max_pose_err_m: float = 5.0  # metres, estimates with a larger x or y error are not published
    require_odometry: bool = True  # false: a fixed reader whose robot frame is the fixed frame
    odom_max_age_s: float = 0.5  # seconds, odometry older (or newer) than this is not used


class RfidLocatorConfig(ComponentConfig):
    """The locator's config: the runtime's tables and the locator's own."""

    reader: ReaderConfig = msgspec.field(default_factory=ReaderConfig)
    path_loss: PathLossConfig = msgspec.field(default_factory=PathLossConfig)
    grid: GridConfig = msgspec.field(default_factory=GridConfig)
    window: WindowConfig = msgspec.field(default_factory=WindowConfig)
    output: OutputConfig = msgspec.field(default_factory=OutputConfig)
    people: dict[str, str] = msgspec.field(default_factory=dict)
    """EPC (hex, any case) -> person id; an unknown EPC is counted and reported, never guessed."""

    def __post_init__(self) -> None:
        for epc in self.people:
            if not is_hex_epc(normalise_epc(epc)):
                raise invalid_key(f"people.{epc}", f"EPC {epc!r} is not hexadecimal: no read could match it")
