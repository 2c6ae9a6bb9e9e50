"""Where each arm's targets lie (marl_arms.evaluation.layout_stats: target_sides, episode_targets)."""

import numpy as np
import pytest

from marl_arms.config import EnvConfig
from marl_arms.envs.parallel_env import DualArmParallelEnv
from marl_arms.envs.tasks import mid_plane, past_mid_plane
from marl_arms.evaluation.layout_stats import episode_targets, target_sides


def test_the_default_right_arm_reaches_across_the_body_more_often_than_the_left():
    sides = target_sides(episodes=400)
    assert set(sides) == {"arm_0", "arm_1"}
    for arm in sides.values():
        assert 0.0 <= arm["front"] <= 1.0 and 0.0 <= arm["past_mid_plane"] <= 1.0
    # The left arm is the right one turned about the vertical, not its mirror image (marl_arms.robot.layout).
    assert sides["arm_0"]["past_mid_plane"] > 2 * sides["arm_1"]["past_mid_plane"]
    assert sides["arm_0"]["past_mid_plane_mean_m"] > sides["arm_1"]["past_mid_plane_mean_m"] + 0.1


def test_without_yaw_the_layout_maps_onto_itself_by_a_half_turn():
    # Turning the world 180 deg about the vertical swaps the two arms: front becomes back, the sides stay alike.
    sides = target_sides(EnvConfig(shoulder_yaw_deg=0.0), episodes=600)
    a0, a1 = sides["arm_0"], sides["arm_1"]
    assert a0["front"] + a1["front"] == pytest.approx(1.0, abs=0.08)
    assert a0["past_mid_plane"] == pytest.approx(a1["past_mid_plane"], abs=0.04)
    assert a0["past_mid_plane_mean_m"] == pytest.approx(a1["past_mid_plane_mean_m"], abs=0.03)


def test_cross_targets_all_lie_past_the_mid_plane():
    sides = target_sides(EnvConfig(task="cross"), episodes=50)
    assert sides["arm_0"]["past_mid_plane"] == 1.0 and sides["arm_1"]["past_mid_plane"] == 1.0


@pytest.mark.parametrize("episodes", [0, -3, 2.5, True])
def test_bad_episode_counts_are_clear_errors(episodes):
    with pytest.raises(ValueError, match="episodes must be an integer >= 1"):
        target_sides(episodes=episodes)


def test_a_moving_target_is_a_clear_error():
    with pytest.raises(ValueError, match="task must be one of"):
        target_sides(EnvConfig(task="track"), episodes=1)


def test_episode_targets_are_those_of_the_evaluation_episodes():
    config = EnvConfig(task="cross")
    past, clearance = episode_targets(config, 3, seed=10_001)
    env = DualArmParallelEnv(config)
    env.reset(seed=10_002)
    assert past.shape == (3, 2) and clearance.shape == (3,) and not np.allclose(past[0], past[1])
    assert np.allclose(past[1], past_mid_plane(env.sim.target_pos[0], *mid_plane(env.sim.base_poses)))
    env.sim.q = env.sim.episode.target_q[0].copy()   # both arms at their targets
    assert clearance[1] == pytest.approx(env.sim.geometry(env.sim.q)[0])
    assert (clearance >= config.collision_threshold).all() and (past > 0).all()
    with pytest.raises(ValueError, match="task must be one of"):
        episode_targets(EnvConfig(task="track"), 1, seed=0)
