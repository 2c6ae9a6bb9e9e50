"""marl_arms: cooperative control of two anthropomorphic 7-DOF arms (PettingZoo env, batched sim, trainers)."""

from marl_arms.config import EnvConfig
from marl_arms.pettingzoo_api import env, parallel_env, raw_env

__all__ = ["EnvConfig", "env", "parallel_env", "raw_env"]
__version__ = "0.2.0"

from marl_arms.gym_env import register as _register_gym

_register_gym()
