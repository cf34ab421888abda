"""Plain numerics of ur5_smfc: no rclpy, no message types, no I/O."""
