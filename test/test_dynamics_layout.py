"""The shape of the core library: the dynamics package's public names, the model/constants
split (the model is a pure description; the kernel derives and caches its own constants per
model) and short functions."""

import ast
import dataclasses
import gc
import pathlib

import hybrid_robot_dynamics as hrd
from hybrid_robot_dynamics import build_model, dynamics
from hybrid_robot_dynamics.dynamics import kernel

PKG = pathlib.Path(hrd.__file__).resolve().parent
PUBLIC = ('BATCH_CHUNK', 'DynamicsResult', 'DynamicsStatus', 'FirstFailures',
          'MIN_SINGULAR_VALUE', 'PlatformState', 'QUATERNION_NORM_TOL', 'STATUS_NAMES',
          'SampleResult', 'inverse_dynamics', 'inverse_dynamics_one', 'inverse_dynamics_status',
          'static_forces')
CORE_FILES = sorted((PKG / 'dynamics').glob('*.py')) + [PKG / f'{m}.py' for m in (
    'model', 'kinematics', 'forward')]
MAX_FUNCTION_LINES = 60
UNROLLED = {('kernel.py', 'leg_loads')}  # the per-leg kernel, unrolled on purpose (its docstring)


def test_the_public_names_of_the_dynamics():
    for name in PUBLIC:
        assert hasattr(dynamics, name), name
    for name in ('inverse_dynamics', 'inverse_dynamics_one', 'inverse_dynamics_status',
                 'PlatformState', 'DynamicsResult', 'SampleResult', 'static_forces'):
        assert getattr(hrd, name) is getattr(dynamics, name), name
    assert not hasattr(dynamics, 'validate_state')


def test_the_model_holds_no_algorithm_constants():
    names = {f.name for f in dataclasses.fields(hrd.RobotModel)}
    assert not names & {'kernel', 'leg_inertia_unw', 'cross_inertia_z'}, names


def test_kernel_constants_are_built_once_per_model_and_dropped_with_it():
    a = build_model()
    b = build_model({'inertia.piston_mass': 1.5})
    ka = kernel.constants(a)
    assert kernel.constants(a) is ka
    kb = kernel.constants(b)
    assert kb is not ka and kb.leg[2] == 1.5 and ka.leg[2] == 0.75
    key = id(b)
    assert key in kernel._CACHE
    del b, kb
    gc.collect()
    assert key not in kernel._CACHE


def test_no_long_functions_in_the_core_library():
    long = []
    for path in CORE_FILES:
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES and (path.name, node.name) not in UNROLLED:
                    long.append(f'{path.name}:{node.name} ({n} lines)')
    assert not long, long
