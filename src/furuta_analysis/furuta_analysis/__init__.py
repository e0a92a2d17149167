"""A recorded run's signals, metrics and HTML reports, and the gap diagnosis's inputs (no rclpy)."""
