"""Shared test setup: a ROS_DOMAIN_ID of this run's own so parallel runs do not collide."""

import os

# OpenBLAS threading on a loaded 2-core machine makes small dense kernels ~90x slower
# (203x203 eigh: 0.52 s vs 0.006 s); one thread per process is faster here.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# Domain ids 0..101 are usable with Fast DDS defaults; derive one from the pid.
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ.setdefault("MPLBACKEND", "Agg")
