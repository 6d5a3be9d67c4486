"""sdfric_ros: digital position control of a disk with viscous damping and Coulomb friction.

The pure core (:mod:`parameters`, :mod:`simulator`, :mod:`stability`,
:mod:`envelope`, :mod:`analysis`) needs only numpy and scipy; the ROS 2 nodes
are thin rclpy wrappers around it.
"""

__version__ = "0.1.0"
