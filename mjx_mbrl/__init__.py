"""mjx_mbrl: model-based RL for the Minitaur (Yang et al., CoRL 2019) on MuJoCo MJX."""

import os as _os
import sys as _sys

# MuJoCo picks its OpenGL backend when it is first imported; headless Linux needs EGL.
if _sys.platform.startswith("linux") and not _os.environ.get("DISPLAY"):
    _os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
