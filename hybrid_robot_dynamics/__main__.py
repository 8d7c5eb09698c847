"""``python -m hybrid_robot_dynamics <verb>``."""

import sys

from .cli import main

sys.exit(main())
