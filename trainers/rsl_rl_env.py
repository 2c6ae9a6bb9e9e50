"""rsl-rl (``rsl-rl-lib`` 5.5.1) ``VecEnv`` adapters of :class:`marl_arms.envs.batched_env.BatchedDualArmEnv`.

=====================  ===========  ==========  ===========================================  =======================
adapter                rows         action      ``policy`` group                             ``critic`` group
=====================  ===========  ==========  ===========================================  =======================
``MultiAgentVecEnv``   2 N agents   (2N, 7)     local observation (38) + agent one-hot (2)   global state (37) + policy
``  critic="local"``   2 N agents   (2N, 7)     local observation + one-hot                  the same as ``policy``
``ResidualVecEnv``     2 N agents   (2N, 7)     as ``MultiAgentVecEnv``                      as ``MultiAgentVecEnv``
``JointVecEnv``        N envs       (N, 14)     both observations (2 · 38)                   the same as ``policy``
=====================  ===========  ==========  ===========================================  =======================

``ResidualVecEnv``'s actions are residuals on a classical controller (:mod:`marl_arms.control.residual`).

Multi-agent rows are env-major (``[e0/arm_0, e0/arm_1, e1/arm_0, ...]``): each agent-row gets its own reward (the
shared collision penalty included in both), and the env's done and time-out flags repeated per agent. The joint
adapter's reward is the sum of both agents' rewards (the team return). Rewards, dones and ``extras["time_outs"]`` are
1-D; ``dones`` include time-outs (there are no terminations). ``extras["costs"]`` (1-D) holds each row's shared
safety cost (:mod:`marl_arms.envs.costs`; both agents of an env get the same), which the constrained trainer reads.
``extras["log"]`` holds per-step means of each weighted reward term (``Reward/<name>``), the position error
(``Metrics/pos_error_mm``; at the last step of the episodes that ended: ``Metrics/final_pos_error_mm``), the
collision rate, the mean safety cost (``Metrics/cost``), the clearance and, with the safety filter in the loop, the
share of env-steps it changed (``Metrics/safety_filter_rate``).

``shield(actions)`` asks the safety filter in the loop what it would make of any actions at the current state, in
the adapter's row layout, without stepping: the shield targets of shield distillation (:mod:`trainers.ppo_shield`).

``OnPolicyRunner.learn(init_at_random_ep_len=True)`` assigns independent random values to ``episode_length_buf``;
the multi-agent adapter maps that buffer onto the envs (arm 0's row of each env wins), so both agents of an env stay
in step.
"""

from __future__ import annotations

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from marl_arms.control.residual import check_residual
from marl_arms.envs.batched_env import BatchedDualArmEnv, BatchedStep
from marl_arms.evaluation.episodes import Controller
from marl_arms.robot.kinematics import NUM_JOINTS
from marl_arms.safety.safe_motion import check_safety_filter

NUM_AGENTS = 2
CRITIC_MODES = ("global", "local")


def env_to_agent_rows(x: torch.Tensor) -> torch.Tensor:
    """Per-env, per-agent values onto agent-rows (env-major). Shape: (N, 2, ...) -> (2N, ...)."""
    return x.reshape(-1, *x.shape[2:])


def agent_rows_to_env(x: torch.Tensor) -> torch.Tensor:
    """Agent-rows back onto envs and agents. Shape: (2N, ...) -> (N, 2, ...)."""
    return x.reshape(-1, NUM_AGENTS, *x.shape[1:])


def repeat_per_agent(x: torch.Tensor) -> torch.Tensor:
    """A per-env value for each of its agent-rows. Shape: (N, ...) -> (2N, ...)."""
    return x.repeat_interleave(NUM_AGENTS, dim=0)


def joint_to_agent_actions(actions: torch.Tensor) -> torch.Tensor:
    """14-D joint actions onto both arms. Shape: (N, 14) -> (N, 2, 7)."""
    return actions.reshape(-1, NUM_AGENTS, NUM_JOINTS)


def agent_to_joint_actions(actions: torch.Tensor) -> torch.Tensor:
    """Both arms' actions as one 14-D action. Shape: (N, 2, 7) -> (N, 14)."""
    return actions.reshape(-1, NUM_AGENTS * NUM_JOINTS)


def step_log(env: BatchedDualArmEnv, step: BatchedStep) -> dict[str, torch.Tensor]:
    """``extras["log"]`` of one step: per-term reward means and task metrics (scalars)."""
    info = step.info
    log = {f"Reward/{name}": value.mean() for name, value in info["reward_terms"].items()}
    log["Metrics/pos_error_mm"] = 1000.0 * info["pos_error"].mean()
    log["Metrics/collision_rate"] = info["collision"].to(env.dtype).mean()
    log["Metrics/cost"] = info["cost"].mean()
    log["Metrics/clearance_mean_m"] = info["clearance"].mean()
    if "safety_filter_slowdown" in info:  # share of env-steps the safety filter in the loop changed
        log["Metrics/safety_filter_rate"] = (info["safety_filter_slowdown"] > 0).any(1).to(env.dtype).mean()
    if bool(step.truncated.any()):  # the error at the last step of the episodes that just ended
        log["Metrics/final_pos_error_mm"] = 1000.0 * info["pos_error"][step.truncated].mean()
    return log


class _BatchedVecEnv(VecEnv):
    """What both adapters share: the wrapped env, device, config and episode length."""

    def __init__(self, env: BatchedDualArmEnv, num_rows: int, num_actions: int) -> None:
        self.env = env
        self.num_envs, self.num_actions = num_rows, num_actions
        self.max_episode_length = env.max_steps
        self.device = env.device
        self.cfg = env.config.to_dict()
        self._obs = self._observe(*env.observe())

    def get_observations(self) -> TensorDict:
        """The observation groups of the current step (batch size ``num_envs``)."""
        return self._obs

    def _observe(self, obs: torch.Tensor, state: torch.Tensor) -> TensorDict:
        raise NotImplementedError

    def _to_env(self, actions: torch.Tensor) -> torch.Tensor:
        """Row actions onto envs and arms. Shape: (rows, A) -> (N, 2, 7)."""
        raise NotImplementedError

    def _from_env(self, actions: torch.Tensor, changed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-env filtered actions (N, 2, 7) and changed flags (N,) onto rows: (rows, A) and (rows,)."""
        raise NotImplementedError

    def _check_row_actions(self, actions: torch.Tensor) -> None:
        """Raises ``ValueError`` unless ``actions`` has this adapter's row shape (num_envs, num_actions)."""
        if tuple(actions.shape) != (self.num_envs, self.num_actions):
            raise ValueError(f"actions must have shape {(self.num_envs, self.num_actions)}, "
                             f"got shape {tuple(actions.shape)}")

    def shield(self, actions: torch.Tensor, margin: float | None = None,
               fast_margin: float | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """What the safety filter in the loop makes of ``actions`` at the current state; nothing is stepped.

        Args:
            actions: Actions in this adapter's row layout (any finite values; the env clips them to [-1, 1]).
                Shape: (num_envs, num_actions).
            margin: Clearance to keep above D (m); None: the env's ``safety_filter_margin``.
            fast_margin: Clearance to keep at full speed (m); None: ``margin`` at every speed
                (:meth:`marl_arms.envs.batched_env.BatchedDualArmEnv.shield_actions`).

        Returns:
            ``(safe, changed)``: the filtered actions (rows of unchanged envs hold the input) and whether the filter
            changed the row's env. Shapes: (num_envs, num_actions), (num_envs,).

        Raises:
            ValueError: when the env has no safety filter in the loop, or for a bad shape; the env is left
                unchanged. With task-space actions the answer is in task-space actions too
                (:meth:`marl_arms.envs.batched_env.BatchedDualArmEnv.shield_actions`).
        """
        env = self.env
        if env.safety_filter_margin is None:
            raise ValueError("shield() needs the safety filter in the loop: build the env with safety_filter_margin "
                             "(safety_filter.in_loop: true)")
        self._check_row_actions(actions)
        for value in (margin, fast_margin):
            if value is not None:
                check_safety_filter(value)
        safe, changed = env.shield_actions(env.check_actions(self._to_env(actions)), margin, fast_margin)
        return self._from_env(safe.to(actions.dtype), changed)

    def _step(self, actions: torch.Tensor) -> tuple[BatchedStep, dict]:
        step = self.env.step(actions)
        self._obs = self._observe(step.observations, step.info["state"])
        return step, {"log": step_log(self.env, step)}


class MultiAgentVecEnv(_BatchedVecEnv):
    """Both arms as separate agent-rows of one batch (parameter-shared MAPPO, or IPPO with ``critic="local"``).

    Args:
        env: The batched env (N envs -> 2N rows).
        critic: ``global`` (the critic group is the agent-specific global state of Yu et al.: global state + the
            agent's local observation + one-hot, MAPPO) or ``local`` (the critic sees only the agent's local
            observation + one-hot, IPPO).
    """

    def __init__(self, env: BatchedDualArmEnv, critic: str = "global") -> None:
        if critic not in CRITIC_MODES:
            raise ValueError(f"critic must be one of {list(CRITIC_MODES)}, got {critic!r}")
        self.critic = critic
        self._one_hot = torch.eye(NUM_AGENTS, dtype=env.dtype, device=env.device).repeat(env.num_envs, 1)  # (2N, 2)
        super().__init__(env, NUM_AGENTS * env.num_envs, NUM_JOINTS)

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """Steps taken in each row's episode (both rows of an env share it). Shape: (2N,)."""
        return repeat_per_agent(self.env.t)

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        self.env.t = agent_rows_to_env(value.to(self.env.t)).select(1, 0).clone()  # arm 0's row sets its env

    def _observe(self, obs: torch.Tensor, state: torch.Tensor) -> TensorDict:
        policy = torch.cat([env_to_agent_rows(obs), self._one_hot], 1)
        critic = policy if self.critic == "local" else torch.cat([repeat_per_agent(state), policy], 1)
        return TensorDict({"policy": policy, "critic": critic}, batch_size=[self.num_envs], device=self.device)

    def _to_env(self, actions: torch.Tensor) -> torch.Tensor:
        return agent_rows_to_env(actions)

    def _from_env(self, actions: torch.Tensor, changed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return env_to_agent_rows(actions), repeat_per_agent(changed)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Steps all envs with agent-row actions (shape (2N, 7)); returns 1-D rewards and dones (2N,)."""
        if tuple(actions.shape) != (self.num_envs, NUM_JOINTS):
            raise ValueError(f"actions must have shape {(self.num_envs, NUM_JOINTS)} (agent-rows, joints), "
                             f"got shape {tuple(actions.shape)}")
        step, extras = self._step(self._to_env(actions))
        dones = repeat_per_agent(step.truncated | step.terminated)
        extras["time_outs"] = repeat_per_agent(step.truncated)
        extras["costs"] = repeat_per_agent(step.info["cost"])
        return self._obs, env_to_agent_rows(step.reward), dones, extras


class ResidualVecEnv(MultiAgentVecEnv):
    """:class:`MultiAgentVecEnv` whose agents learn a residual on a classical controller
    (:mod:`marl_arms.control.residual`).

    Each step the env gets ``clip(base(obs, state) + scale · a, -1, 1)``, ``base`` evaluated on every env's current
    observation and state (once per step, as in the evaluation's
    :func:`marl_arms.control.residual.residual_controller`); :meth:`shield` answers in residual actions, ``(filtered -
    base) / scale``, so shield distillation teaches the residual what the filter does to the sum.

    Args:
        env: The batched env (N envs -> 2N rows).
        base: The classical controller, ``base(obs (N, 2, O), state (N, S)) -> (N, 2, 7)`` (numpy, float64).
        scale: Weight of the residual action (> 0).
        critic: As :class:`MultiAgentVecEnv`.
    """

    def __init__(self, env: BatchedDualArmEnv, base: Controller, scale: float, critic: str = "global") -> None:
        check_residual(None, scale)
        self._base_controller, self.scale = base, float(scale)
        super().__init__(env, critic)  # its first observation sets ``self._base``

    def _observe(self, obs: torch.Tensor, state: torch.Tensor) -> TensorDict:
        base = self._base_controller(obs.detach().cpu().double().numpy(), state.detach().cpu().double().numpy())
        self._base = torch.as_tensor(base, dtype=self.env.dtype, device=self.device)
        return super()._observe(obs, state)

    def _to_env(self, actions: torch.Tensor) -> torch.Tensor:
        return (self._base + self.scale * agent_rows_to_env(actions)).clamp(-1.0, 1.0)

    def _from_env(self, actions: torch.Tensor, changed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return super()._from_env((actions - self._base.to(actions)) / self.scale, changed)


def multi_agent_vec_env(env: BatchedDualArmEnv, critic: str,
                        residual: tuple[Controller, float] | None = None) -> MultiAgentVecEnv:
    """:class:`MultiAgentVecEnv`, or with ``residual = (base, scale)`` its :class:`ResidualVecEnv`."""
    if residual is None:
        return MultiAgentVecEnv(env, critic)
    return ResidualVecEnv(env, *residual, critic=critic)


class JointVecEnv(_BatchedVecEnv):
    """One row per env and one 14-D action for both arms (a single centralised agent).

    Args:
        env: The batched env (N envs -> N rows).
    """

    def __init__(self, env: BatchedDualArmEnv) -> None:
        super().__init__(env, env.num_envs, NUM_AGENTS * NUM_JOINTS)

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """Steps taken in each env's episode. Shape: (N,)."""
        return self.env.t

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        self.env.t = value.to(self.env.t).clone()

    def _observe(self, obs: torch.Tensor, state: torch.Tensor) -> TensorDict:
        both = obs.reshape(obs.shape[0], -1)  # arm 0's observation, then arm 1's
        return TensorDict({"policy": both, "critic": both}, batch_size=[self.num_envs], device=self.device)

    def _to_env(self, actions: torch.Tensor) -> torch.Tensor:
        return joint_to_agent_actions(actions)

    def _from_env(self, actions: torch.Tensor, changed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return agent_to_joint_actions(actions), changed

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Steps all envs with joint actions (shape (N, 14)); the reward is both agents' sum. Shapes (N,)."""
        if tuple(actions.shape) != (self.num_envs, NUM_AGENTS * NUM_JOINTS):
            raise ValueError(f"actions must have shape {(self.num_envs, NUM_AGENTS * NUM_JOINTS)} (envs, both arms' "
                             f"joints), got shape {tuple(actions.shape)}")
        step, extras = self._step(joint_to_agent_actions(actions))
        extras["time_outs"] = step.truncated
        extras["costs"] = step.info["cost"]
        return self._obs, step.reward.sum(1), step.truncated | step.terminated, extras
