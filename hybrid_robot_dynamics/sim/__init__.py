"""The robot in simulation: a MuJoCo closed-chain plant, the reference actuator controller and
the closed loop without DDS.

This subpackage needs ``mujoco`` (and numpy); the core library never imports it. Nothing here
imports rclpy: the ROS executables built on it live in :mod:`hybrid_robot_dynamics.ros`.

* :mod:`.builder` -- a :class:`~hybrid_robot_dynamics.model.RobotModel` plus the ``sim.*``
  parameters in, a ``mujoco.MjModel`` out (with the addresses the plant reads);
* :mod:`.plant` -- :class:`~.plant.Plant` (reset to a pose, step with six actuator forces,
  read the actuators and the platforms) and :func:`~.plant.plant_inverse_dynamics` (MuJoCo's
  own inverse dynamics of the plant, the independent check of the library's forces);
* :mod:`.controller` -- the actuator-space PD plus feedforward law (pure numpy);
* :mod:`.loop` -- closed loop, open loop and forces-from-CSV runs;
* :mod:`.cli` -- the ``closed-loop`` verb.
"""
