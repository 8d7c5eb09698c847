"""The message boundary: CDR bytes <-> the library's arrays, for the node and for ``process``.

Pure Python + numpy (never rclpy): the bytes are read and written with layouts derived from
the installed ``.msg`` definitions.

* :mod:`.cdr` -- layouts from the ``.msg`` definitions, a reader that accepts and refuses
  exactly what rclpy's deserialization does, batch gathers, template encoding;
* :mod:`.setpoint` -- the setpoint codec for N >= 1 messages and its one validator;
* :mod:`.encoder` -- the output encoder (one sample or N) and what may be published;
* :mod:`.joint_state` -- measured JointStates (``record``'s bags of ``joint_states``) for N
  messages, the six actuators in the order A..F (``identify``).
"""
