"""The ROS 2 side: rclpy nodes (thin wrappers), their pure logic and parameters, and the process tooling.

Only this subpackage imports rclpy -- and not ``logic`` nor ``params``, which are pure.
Importing ``sdfric_ros.ros`` itself imports nothing of ROS.

``logic``      the nodes' logic without rclpy: plant model, P law, period stats, monitor
``params``     the one parameter spec table (types, defaults, ranges, read-only), recording included
``runtime``    QoS, the executor, signals and the one main loop of every process
``node``       the node base: validated parameters, diagnostics, dropped-message counting
``plant``, ``controller``, ``monitor``   the executables
``recorder``   raw-subscription bag recording (the monitor's; standalone too)
``replay``     the replay executable
``harness``    start the nodes as processes on an isolated domain and collect (tests, ``sdfric loop``, bench)
``echo``       the raw rclpy round-trip reference of the benchmark
"""
