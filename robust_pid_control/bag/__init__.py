"""Reading and writing rosbag2-compatible MCAP bags (storage ``mcap``, serialization ``cdr``)."""
