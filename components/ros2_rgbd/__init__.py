"""A ROS 2 RGB-D camera (sensor_msgs/msg/Image colour and depth, CameraInfo; CDR from zenoh-bridge-ros2dds)
into mmr RGBDFrames for the vision component."""
