"""sdfric_ros: digital position control of a disk with viscous damping and Coulomb friction.

Subpackages, imports pointing one way (``cli -> bench -> ros -> {bags, charts} -> core``):

``core``    the pure physics, stability, envelope estimation, configuration and errors (numpy, scipy)
``bags``    rosbag2 MCAP bags: write, read, decode, analyse (no ROS needed)
``charts``  stability charts, time histories and the report (matplotlib, Agg)
``ros``     the rclpy nodes, their pure logic and parameters, the process runtime and harness
``bench``   the benchmarks behind BENCHMARKS.md
``cli``     the ``sdfric`` command line

See docs/design.md for the contracts (CLI keys, topics, parameters, bag format).
"""

__version__ = "0.1.0"
