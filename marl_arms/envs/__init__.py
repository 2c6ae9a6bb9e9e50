"""The environments: one simulation, two implementations proved equal step by step.

======================  =============================================================================
``layout_spec``         the observation and state layout both envs use (slots, dims, the affine map)
``simulator``           one env in numpy: state, transition, ρ0
``parallel_env``        the PettingZoo ParallelEnv on it, with coal distances (the referee); the env card
``pettingzoo_api``      ``parallel_env``, ``raw_env`` (AEC), ``env`` (AEC with PettingZoo's wrappers)
``gym_env``             a single-agent Gymnasium view (one agent drives both arms)
``batched_env``         N envs as torch tensors, CPU or CUDA (training); equal to the ParallelEnv. It composes
                        ``batched_sampler`` (ρ0, close starts), ``batched_actions`` (delta / absolute / task),
                        ``batched_shield`` (the safety filter in the loop), ``batched_observations``
``tasks``               targets and starts of reach, cross and track (ρ0)
``rewards``             reward terms as small pure functions (numpy or torch); ``fast_rewards`` compiled
``costs``               the shared safety cost of constrained training
``obstacle_scenarios``  static and moving obstacles drawn per episode near the straight paths
``obstacle_episode``    an episode's obstacles at every step (``Episode.obstacles``, the batched paths)
``obstacle_views``      what the agents and the critic observe of the obstacles
======================  =============================================================================
"""
