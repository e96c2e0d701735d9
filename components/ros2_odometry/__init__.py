"""ROS 2 odometry (nav_msgs/msg/Odometry in CDR, from zenoh-bridge-ros2dds) into mmr Odometry."""
