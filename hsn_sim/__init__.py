"""hsn_sim: hierarchical style-based motion synthesis, tracked by a physically simulated humanoid."""

import os as _os

# Without a display MuJoCo can only render offscreen, through EGL; it reads this when first imported.
if not (_os.environ.get("DISPLAY") or _os.environ.get("WAYLAND_DISPLAY")):
    _os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"

from hsn_sim import envs as _envs  # noqa: E402,F401  (registers hsn_sim/Track-v0)
