"""rosbag2 MCAP writing and reading; the reading side needs no rclpy."""
