"""File and wire formats: parameter files, rosbag2 MCAP bags, CDR codecs."""
