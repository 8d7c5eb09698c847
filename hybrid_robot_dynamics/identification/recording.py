"""A recording of the six actuators from a bag: stamps, strokes, stroke rates, efforts.

:func:`read_recording` reads every ``sensor_msgs/msg/JointState`` of one topic of a rosbag2
MCAP bag (the package's reader, :mod:`..bag.reader`, and the JointState codec,
:mod:`..codec.joint_state`: no rclpy, nothing the bag names is imported) and checks it:

* the topic exists and has the JointState type;
* every message names ``actuator_A`` .. ``actuator_F`` (any order, other joints allowed) and
  gives position and effort for them; velocity in every message or in none;
* every value is finite;
* at most :data:`MAX_SAMPLES` messages.

The first refused message stops the reading with one line naming its index and the field.
Stamps are ``header.stamp``; when every stamp is zero (a driver that does not stamp), the
bag's log times are used instead, and :attr:`Recording.notes` says so. Ordering the stamps,
gaps and duplicates are :mod:`.signals`' business.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ..bag.errors import BagError
from ..bag.reader import BagReader
from ..codec.joint_state import JOINT_STATE_TYPE, JointStates, decode_joint_states, error_text
from ..model import LEG_NAMES
from .errors import RecordingError

MAX_SAMPLES = 2_000_000
"""The most JointState messages read (33 min at 1 kHz): beyond, the bag is refused before its
values are decoded (memory stays bounded: about 150 bytes per sample)."""


@dataclass
class Recording:
    """What a bag holds of the actuators, in message order.

    ``stamp_ns`` (N,) int64; ``stroke`` lambda (N, 6) m; ``stroke_rate`` v (N, 6) m/s or None
    when the messages carry no velocity; ``effort`` f (N, 6) N; legs A..F. ``source`` names
    the bag and the topic; ``notes`` lists what was done that a user should know.
    """

    stamp_ns: np.ndarray
    stroke: np.ndarray
    stroke_rate: np.ndarray | None
    effort: np.ndarray
    source: str = ''
    notes: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.stamp_ns)

    @property
    def duration_s(self) -> float:
        if len(self) < 2:
            return 0.0
        return float(np.max(self.stamp_ns) - np.min(self.stamp_ns)) * 1e-9


def check_finite(rec: Recording) -> None:
    """:class:`RecordingError` naming the first sample, field and actuator that is not
    finite."""
    for name, a in (('position', rec.stroke), ('velocity', rec.stroke_rate),
                    ('effort', rec.effort)):
        if a is None:
            continue
        bad = ~np.isfinite(a)
        if bad.any():
            i, k = np.argwhere(bad)[0]
            raise RecordingError(f'{rec.source}.{name}', float(a[i, k]),
                                 f'actuator_{LEG_NAMES[k]} is not finite', sample=int(i),
                                 leg=LEG_NAMES[k])


def read_recording(bag: str | os.PathLike, topic: str = '/joint_states') -> Recording:
    """The recording of ``topic`` in ``bag`` (see the module docstring). Raises
    :class:`RecordingError` (or the bag reader's :class:`~..bag.errors.BagError`, turned into
    a :class:`RecordingError` naming the bag)."""
    try:
        with BagReader(bag) as reader:
            try:
                info = reader.topic(topic)
            except BagError as err:
                raise RecordingError(str(topic), None, str(err)) from None
            if info.type != JOINT_STATE_TYPE:
                raise RecordingError(info.name, info.type, f'has type {info.type}, expected '
                                     f'{JOINT_STATE_TYPE}')
            source = f'{bag}:{info.name}'
            n = info.message_count
            if n > MAX_SAMPLES:
                raise RecordingError(source, f'{n} messages', f'more than {MAX_SAMPLES} '
                                     'samples; cut the bag to the exciting motion')
            parts: list[JointStates] = []
            logs: list[np.ndarray] = []
            first = 0
            for _, arrays in reader.iter_chunks([info.name]):
                if not len(arrays):
                    continue
                js, rejected = decode_joint_states(arrays.buf, arrays.offset, arrays.size)
                if rejected:
                    i, err = rejected[0]
                    more = f' ({len(rejected)} messages of this chunk refused)' if len(
                        rejected) > 1 else ''
                    raise RecordingError(f'{source} message {first + i}', None,
                                         error_text(err) + more)
                js.index = js.index + first
                parts.append(js)
                logs.append(np.asarray(arrays.log_time, dtype=np.int64))
                first += len(arrays)
    except BagError as err:
        raise RecordingError(str(bag), None, str(err)) from None
    js = JointStates.concatenate(parts)
    if not len(js):
        raise RecordingError(source, None, 'no JointState message')
    notes = []
    if not js.has_effort.all():
        i = int(np.argmin(js.has_effort))
        raise RecordingError(f'{source}.effort', None, 'empty: identification needs the '
                             'measured actuator forces in effort', sample=i)
    rate = js.velocity
    if not js.has_velocity.all():
        if js.has_velocity.any():
            notes.append(f'velocity given in {int(js.has_velocity.sum())} of {len(js)} '
                         'messages: the stroke rates are taken from the strokes for all')
        else:
            notes.append('no velocity in the messages: the stroke rates are taken from the '
                         'strokes')
        rate = None
    stamps = js.stamp_ns
    if not stamps.any():
        stamps = np.concatenate(logs)
        notes.append('every header.stamp is zero: the bag\'s log times are used')
    rec = Recording(stamps, js.position, rate, js.effort, source, notes)
    check_finite(rec)
    return rec
