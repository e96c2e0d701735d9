"""`python -m components.ros2_markers etc/ros2_markers.toml`: runs the fused objects' ROS 2 publisher."""

from components.ros2_markers.component import Ros2Markers

if __name__ == "__main__":
    raise SystemExit(Ros2Markers.main())
