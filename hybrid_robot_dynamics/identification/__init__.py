"""Identification of the robot's inertial parameters from recorded actuator data (a tool
layer: it imports scipy and cvxpy; the library stays numpy only).

* :mod:`.recording` -- a bag's JointStates as strokes, stroke rates and efforts, checked;
* :mod:`.signals` -- uniform segments from the stamps, zero-phase filters, derivatives;
* :mod:`.pipeline` -- the observation equations (kinematics, regressor, parallel filtering,
  decimation) and the fits;
* :mod:`.solve` -- base parameters, weighted least squares, the excitation check, the
  physically consistent fit (a semidefinite program: cvxpy with Clarabel);
* :mod:`.inertial` -- the params file's values <-> the regressor's vector, the bodies'
  pseudo-inertia matrices, the params-file writer;
* :mod:`.report` -- the JSON report, the summary, the plot;
* :mod:`.synthetic` -- recordings from the library's own forces (a robot with a payload,
  noisy efforts, a JointState bag), for the tests, the bench and trying it out;
* :mod:`.errors`, :mod:`.threads` (one BLAS thread for the fits).

The verb: :mod:`hybrid_robot_dynamics.verbs.identify`; the method: doc/identification.md.
"""
