"""marl_arms: cooperative control of two anthropomorphic 7-DOF arms (PettingZoo env, batched sim, safety filter).

Subpackages: ``robot`` (kinematics, layout, capsule distances), ``envs`` (the simulation, the PettingZoo,
Gymnasium and batched envs, tasks, rewards), ``control`` (IK, task-space map, tracker), ``safety`` (the filter),
``evaluation`` (metrics of any controller). The learning side lives in the ``trainers`` package, above this one.
"""

import sys as _sys

from marl_arms._moved import alias_clashing_names as _alias_clashing_names
from marl_arms._moved import install as _install_moved_modules

_install_moved_modules()

from marl_arms.config import EnvConfig  # noqa: E402 - after the finder, so old names resolve everywhere below
from marl_arms.envs.pettingzoo_api import env, parallel_env, raw_env  # noqa: E402

__all__ = ["EnvConfig", "env", "parallel_env", "raw_env"]
__version__ = "0.2.0"

_alias_clashing_names(_sys.modules[__name__])

from marl_arms.envs.gym_env import register as _register_gym  # noqa: E402 - after the env it registers

_register_gym()
