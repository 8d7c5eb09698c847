"""The cylinders' ends: a stroke stops at [-l1, l2 - l1] (the piston's inner end at the
cylinder's base, or at its open end), as a real cylinder's end stops do, and reaching one is
reported, naming the leg, the end and the stroke: ``Plant.end_stop`` and the loop summary's
``end_stop``. Before, the plant had no ends: with zero force a piston reached 42 m and the
lower platform fell to z = -43 m in 3 s, while the run reported nothing.

Identities: with the stops out of reach, a run is the same to the last bit as with the
stops removed from the compiled model; the fallen robot comes to rest on the stops (the
lower legs at -l1, the platform at the height the kinematics give for that stroke)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from hybrid_robot_dynamics import build_model
from hybrid_robot_dynamics.errors import StateError
from hybrid_robot_dynamics.kinematics import joint_positions
from hybrid_robot_dynamics.sim.controller import controller_gains
from hybrid_robot_dynamics.sim.loop import closed_loop, open_loop
from hybrid_robot_dynamics.sim.plant import Plant

MODEL = build_model()
LO, HI = -MODEL.l1, MODEL.l2 - MODEL.l1
STATIC = np.array([66.03125] * 3 + [-2.59351] * 3)
PENETRATION_M = 1e-3
"""How far a stroke may pass its end while the stop takes a fall at about 2 m/s (measured:
87 um at 1.8 m/s; at rest on the stop below 1e-8 m)."""


def _strokes_over(plant: Plant, force, seconds: float) -> np.ndarray:
    lam = []
    for _ in range(round(seconds / 1e-3)):
        assert plant.advance(force, 10) == 10, plant.diverged
        lam.append(plant.actuators()[0])
    return np.array(lam)


@pytest.mark.parametrize('lock', [True, False])
def test_with_zero_force_the_robot_falls_onto_its_end_stops(lock):
    plant = Plant(MODEL, {'sim.translation_lock': lock})
    lam = _strokes_over(plant, np.zeros(6), 3.0)
    assert plant.diverged is None
    assert lam.min() >= LO - PENETRATION_M and lam.max() <= HI + PENETRATION_M, \
        (lam.min(), lam.max())
    if lock:  # the lower legs rest on their lower stops
        assert np.all(np.abs(lam[-1, :3] - LO) < 1e-6), lam[-1]
        G = plant.platforms()[0]
        assert 0.2 < G[2] < MODEL.h, G
    # (without the lock the platform yaws off its lower stops and, the plant having no
    # contacts, sinks through the base plane until the legs hang at their upper stops)
    assert plant.end_stop is not None, 'no end stop reported'
    assert 'lower end' in plant.end_stop and 'stroke' in plant.end_stop
    assert any(f'leg {leg}' in plant.end_stop for leg in 'ABC'), plant.end_stop
    assert plant.end_stop_hits >= 1
    stops = plant.end_stops()
    assert {leg for leg, _, _ in stops} >= set('ABC'), stops
    assert all(end == ('lower' if lock else 'upper') for leg, end, _ in stops if leg in 'ABC')


def test_at_rest_on_the_stops_the_platform_is_where_the_strokes_put_it():
    plant = Plant(MODEL)
    _strokes_over(plant, np.zeros(6), 3.0)
    G, q, _ = plant.platforms()
    from hybrid_robot_dynamics.kinematics import quaternion_to_matrix
    S1, S4 = joint_positions(MODEL, G[None], quaternion_to_matrix(q[None]))
    L = np.linalg.norm(S4[0] - S1[0], axis=1)
    np.testing.assert_allclose(L[:3] - MODEL.L0, LO, atol=1e-6)


def test_a_push_beyond_the_stroke_stops_at_the_open_end():
    plant = Plant(MODEL)
    lam = _strokes_over(plant, STATIC + np.array([400.0] * 3 + [0.0] * 3), 2.0)
    assert plant.diverged is None
    assert lam[:, :3].max() <= HI + PENETRATION_M, lam[:, :3].max()
    assert np.abs(lam[-1, :3] - HI).max() < 1e-6, lam[-1]
    assert 'upper end' in plant.end_stop, plant.end_stop


def test_stops_out_of_reach_change_no_bit_of_a_run():
    """The exact-force open loop with the stops and with them removed from the compiled
    model: the same figures to the last bit, and no end stop."""
    with_stops = Plant(MODEL)
    without = Plant(MODEL)
    without.mj_model.jnt_limited[:] = 0
    a = open_loop(MODEL, with_stops, 'general', duration=1.0)
    b = open_loop(MODEL, without, 'general', duration=1.0)
    assert a.diverged is None and a.end_stop is None
    np.testing.assert_array_equal(a.position_error, b.position_error)
    np.testing.assert_array_equal(a.stroke_error, b.stroke_error)
    assert np.array_equal(with_stops.mj_data.qpos, without.mj_data.qpos)


def test_an_end_stop_is_in_the_loop_summary():
    gains = controller_gains({'kp': [0.0], 'kd': [0.0], 'feedforward': False})
    s = closed_loop(MODEL, Plant(MODEL), 'general', gains, duration=1.0).summary()
    assert s['diverged'] is None
    assert s['end_stop'] and 'lower end' in s['end_stop'], s
    s = closed_loop(MODEL, Plant(MODEL), 'general', controller_gains(), duration=0.2).summary()
    assert s['end_stop'] is None, s


def test_a_reset_outside_the_cylinder_is_refused():
    plant = Plant(MODEL)
    with pytest.raises(StateError) as info:
        plant.reset((0.0, 0.0, 0.2), (0.0, 0.0, 0.0, 1.0))  # lower legs shorter than l3
    text = str(info.value)
    assert 'leg A' in text and 'stroke' in text and f'{LO:.6g}' in text, text
    plant.reset((0.0, 0.0, MODEL.h), (0.0, 0.0, 0.0, 1.0))
    assert plant.end_stop is None and plant.end_stops() == []


def test_closed_loop_json_names_the_end_stop(tmp_path):
    out = subprocess.run([sys.executable, '-m', 'hybrid_robot_dynamics', 'closed-loop',
                          '--scenario', 'general', '--duration', '1.0', '--no-feedforward',
                          '--kp', '0', '--kd', '0'],
                         check=False, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert 'Traceback' not in out.stderr, out.stderr
    s = json.loads(out.stdout.strip().splitlines()[-1])
    assert s['end_stop'] and 'leg' in s['end_stop'] and 'lower end' in s['end_stop'], s
