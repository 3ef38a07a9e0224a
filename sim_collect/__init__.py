"""The simulated bin-picking cell: MuJoCo physics, Ruckig motion, MCAP logs.

Rendering is headless: MuJoCo is told to use EGL unless the caller chose a GL backend.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
