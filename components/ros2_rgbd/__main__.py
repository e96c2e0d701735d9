"""`python -m components.ros2_rgbd etc/ros2_rgbd.toml`: runs the ROS 2 RGB-D camera adapter."""

from components.ros2_rgbd.component import Ros2Rgbd

if __name__ == "__main__":
    raise SystemExit(Ros2Rgbd.main())
