"""The MPI's fused objects back into ROS 2 (visualization_msgs/msg/MarkerArray for RViz, PoseArray of the
persons), in CDR for zenoh-bridge-ros2dds."""
