"""Shared test setup: a ROS_DOMAIN_ID of this run's own so parallel runs do not collide."""

import os

# Domain ids 0..101 are usable with Fast DDS defaults; derive one from the pid.
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ.setdefault("MPLBACKEND", "Agg")
