"""Test helpers over the codec: decoders of the output topics of a bag chunk (the product
only encodes them), setpoint encoders with the test defaults, and the chunk decoder of
``process`` under short names (``cdr.*``, ``setpoint.*``)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from hybrid_robot_dynamics import interface
from hybrid_robot_dynamics.codec import cdr as _cdr
from hybrid_robot_dynamics.codec import setpoint as _sp

FLOAT64_MULTI_ARRAY = _cdr.spec('std_msgs/msg/Float64MultiArray')
JOINT_STATE = _cdr.spec('sensor_msgs/msg/JointState')
WRENCH_STAMPED = _cdr.spec('geometry_msgs/msg/WrenchStamped')
WRENCH_LEAVES = tuple(('wrench', part, axis) for part in ('force', 'torque')
                      for axis in ('x', 'y', 'z'))


def _layouts(arrays, spec):
    """``(layout, message indices)`` of the messages of a MessageArrays (every message
    parses: these are bags we wrote or rclpy serialized)."""
    for size, idx in _cdr.split_by_size(np.asarray(arrays.size)):
        rows = _cdr.rows_of(arrays.buf, np.asarray(arrays.offset)[idx], size)
        groups, errors = _cdr.group_layouts(rows, spec)
        assert not errors, errors
        for lay, mask in groups:
            yield lay, rows[mask], idx[mask]


def decode_float64_arrays(arrays) -> list[np.ndarray]:
    out: list[Any] = [None] * len(arrays)
    for lay, rows, idx in _layouts(arrays, FLOAT64_MULTI_ARRAY):
        vals = _cdr.gather(rows, lay, [('data', i) for i in range(lay.counts[('data',)])])
        for j, v in zip(idx, vals):
            out[j] = v
    return out


def decode_joint_states(arrays) -> dict[str, Any]:
    n = len(arrays)
    stamp = np.empty(n, dtype=np.int64)
    names: list = [None] * n
    fields = {f: [None] * n for f in ('position', 'velocity', 'effort')}
    for lay, rows, idx in _layouts(arrays, JOINT_STATE):
        stamp[idx] = _cdr.stamp_ns(rows, lay)
        nm = tuple(lay.strings[('name', i)] for i in range(lay.counts[('name',)]))
        for f in fields:
            vals = _cdr.gather(rows, lay, [(f, i) for i in range(lay.counts[(f,)])])
            for j, v in zip(idx, vals):
                fields[f][j] = v
        for j in idx:
            names[j] = nm
    out: dict[str, Any] = {'stamp_ns': stamp, 'name': names}
    for f, vals in fields.items():
        try:
            out[f] = np.array(vals, dtype=float)
        except ValueError:
            out[f] = vals
    return out


def decode_wrench_stamped(arrays) -> dict[str, Any]:
    n = len(arrays)
    stamp = np.empty(n, dtype=np.int64)
    frame: list = [None] * n
    wrench = np.empty((n, 6))
    for lay, rows, idx in _layouts(arrays, WRENCH_STAMPED):
        stamp[idx] = _cdr.stamp_ns(rows, lay)
        wrench[idx] = _cdr.gather(rows, lay, WRENCH_LEAVES)
        for j in idx:
            frame[j] = lay.strings[('header', 'frame_id')]
    return {'stamp_ns': stamp, 'frame_id': frame, 'wrench': wrench}


cdr = SimpleNamespace(
    FLOAT64_MULTI_ARRAY=FLOAT64_MULTI_ARRAY, JOINT_STATE=JOINT_STATE,
    WRENCH_STAMPED=WRENCH_STAMPED, serialize=_cdr.serialize,
    decode_float64_arrays=decode_float64_arrays, decode_joint_states=decode_joint_states,
    decode_wrench_stamped=decode_wrench_stamped)


def _encode_setpoints(stamp_ns, state, h, frame_id=interface.BASE_FRAME_DEFAULT,
                      joint_names=interface.PLATFORM_JOINTS, with_motion=True):
    return _sp.encode_setpoints(stamp_ns, state, h, frame_id, joint_names, with_motion)


def _setpoint_encoder(frame_id=interface.BASE_FRAME_DEFAULT,
                      joint_names=interface.PLATFORM_JOINTS, with_motion=True):
    return _sp.setpoint_encoder(frame_id, joint_names, with_motion)


def _decode(arrays, first_index, h, base_frame=interface.BASE_FRAME_DEFAULT, max_points=None):
    from hybrid_robot_dynamics.bag.process import decode_setpoints
    from hybrid_robot_dynamics.params import spec
    return decode_setpoints(arrays, first_index, h, base_frame,
                            spec('max_points').default if max_points is None else max_points)


setpoint = SimpleNamespace(
    SETPOINT_TYPE=interface.SETPOINT.type, DEFAULT_BASE_FRAME=interface.BASE_FRAME_DEFAULT,
    encode_setpoints=_encode_setpoints, setpoint_encoder=_setpoint_encoder, decode=_decode)
