"""The robot model: the paper's 7-DOF arm, the two-arm layout, the exact distances between link capsules (and
obstacles), and the arm's dynamics.

=====================  ==============================================================================
``kinematics``         Table 1's DH forward kinematics, numpy or torch (the reference implementation)
``fast_fk``            the same FK of both arms, allocation-free with numba (the ParallelEnv's hot path)
``torch_fk``           the same FK batched in torch, batch last (the batched env's hot path)
``layout``             the base poses of the two arms on the torso
``orientation``        orientation errors of pose targets
``collision``          the capsule model and signed distances with coal (the referee)
``segment_distance``   closed-form capsule distances in torch, proved equal to coal (the accelerator)
``geometry``           FK + distances of a batch of configurations, torch or coal backend (env, filter, IK)
``obstacles``          sphere and capsule obstacles (static and moving), validated, batched as tensors
``obstacle_distance``  link-obstacle distances, coal and closed-form torch, proved equal
``dynamics``           the arm's dynamic model with Pinocchio (inertias, friction, torque limits), RNEA of steps
``torch_dynamics``     the same inverse dynamics batched in torch, proved equal to Pinocchio
=====================  ==============================================================================
"""
