"""plow_slip_ros: quasi-static slip model of a plowing unit and its ROS 2 steering aid."""
