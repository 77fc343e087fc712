"""arcollide: sensorless collision detection toolkit for robot arms.

Identification (friction, payload, inertial corrections), momentum-observer
collision detection with rate residual and velocity-error gating, tuning and
reports, from ordinary joint logs (ROS 2 MCAP bags, CSV, Parquet).
"""

__version__ = "0.1.0"
