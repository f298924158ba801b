"""The ROS-free pipeline: timestamped input samples in, one cycle's outputs out."""
