"""rosbag2 bags (MCAP, CDR) written crash-safe and read back, and rig logs imported as bags."""
