"""The LIDAR leg/person component: laser scans and odometry in over Zenoh, persons out.

    python -m components.lidar_legs_cpp etc/lidar_legs.toml

Subscribes to `<robot>/<input.laser_key>` (mmr LaserScan), optionally to `<input.ros2_key>` (ROS 2
sensor_msgs/msg/LaserScan in CDR, e.g. from zenoh-bridge-ros2dds) and to `<robot>/<input.odom_key>`
(Odometry); publishes DetectedObjects on `<robot>/objects/<output.generator>` (BLOCK). The work is
`worker.LidarWorker`'s; this class connects it to the runtime, whose heartbeat carries its counters.
"""

from __future__ import annotations

from components.lidar_legs_cpp.detector import ModelError
from components.lidar_legs_cpp.settings import LidarLegsConfig
from components.lidar_legs_cpp.worker import LidarWorker, ros2_scan_to_message
from mmr.component import Rejected, WorkerComponent
from mmr.messages import MessageError


class LidarLegs(WorkerComponent[LidarLegsConfig]):
    """LIDAR leg and person detector: LaserScan -> persons (type=person, id unknown) in the fused frame."""

    config_type = LidarLegsConfig
    config_errors = (OSError, ValueError, ModelError)  # ModelError: a model file that is none

    def make_worker(self) -> LidarWorker:
        return LidarWorker(self.config)  # loads the model: a bad one fails with its reason

    def setup(self) -> None:
        super().setup()  # laser scans and odometry: LidarWorker.inputs
        cfg = self.config
        if cfg.input.ros2_key:  # an absolute key: what zenoh-bridge-ros2dds publishes
            self.subscribe_raw(cfg.input.ros2_key, self.on_ros2_scan, queue_size=cfg.input.queue_size,
                               expected=True)  # configured, so a robot's laser should be there

    def on_ros2_scan(self, payload: bytes, key: str) -> None:
        self.count("received_ros2")
        try:
            scan = ros2_scan_to_message(payload)
        except MessageError as err:
            raise Rejected("malformed_ros2", str(err)) from err
        self.publish(self.worker.on_scan(scan))
