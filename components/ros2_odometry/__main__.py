"""`python -m components.ros2_odometry etc/ros2_odometry.toml`: runs the ROS 2 odometry adapter."""

from components.ros2_odometry.component import Ros2Odometry

if __name__ == "__main__":
    raise SystemExit(Ros2Odometry.main())
