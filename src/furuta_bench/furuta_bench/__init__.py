"""The echo floor: a bare two-process rclpy echo, the benchmark the control loop is held to."""
