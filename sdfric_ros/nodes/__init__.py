"""The ROS 2 nodes (rclpy): ``plant``, ``controller``, ``monitor`` -- thin wrappers around :mod:`sdfric_ros.loop`.

Importing this package does not import rclpy; each node module does.
"""
