"""rclpy nodes: thin shells that convert messages to arrays and call ur5_smfc.core."""
