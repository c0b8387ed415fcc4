"""The physics tracker: MuJoCo humanoid with fingers, batched tracking env, the paper's reward, PPO."""

import os

# Headless rendering by default (as hoigen.cli and hoigen.io.video): MuJoCo picks its GL backend
# when it is first imported, which the physics modules may do before any renderer.
os.environ.setdefault("MUJOCO_GL", "egl")
