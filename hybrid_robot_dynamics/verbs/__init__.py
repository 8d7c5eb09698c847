"""The command line's verbs as typed functions (one module per verb); ``cli.py`` builds the
parser and dispatches to them.

* :mod:`.identify` -- ``identify``: inertial parameters from a bag of ``joint_states``.
"""
