"""ROS 2 (Jazzy, rclpy) layer of :mod:`hybrid_robot_dynamics`.

* :mod:`.qos` -- the declared topics (:mod:`..interface`) as rclpy endpoints and QoS profiles;
* :mod:`.parameters` -- the library's declaration table as rclpy parameter descriptors;
* :mod:`.node` -- the ``inverse_dynamics`` node (executable ``inverse_dynamics_node``);
* :mod:`.runtime` -- executors, spin loops, start-up and signal handling for every executable;
* :mod:`.setpoint_publisher` -- the paper's scenarios on ``setpoint``;
* :mod:`.demo` -- ``make demo``: both executables as separate processes, CSV and plot.

Messages are decoded and encoded by :mod:`..codec` (pure numpy, shared with ``process``).
Only this subpackage (and ``bag``'s ``record`` / ``play``) imports rclpy; the library never
does.
"""
