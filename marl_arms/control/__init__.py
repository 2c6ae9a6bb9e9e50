"""Classical control: the IK reference, the task-space action map, the resolved-rate tracker, residual control.

==================  ===========================================================================
``ik``              batched damped-least-squares IK and the analytic Jacobian
``task_space``      task-space actions (end-effector twist + elbow) mapped to joint steps
``tracker``         the classical resolved-rate tracker with the trajectory's velocity fed forward
``planner``         IK goals and a collision-free joint-space path with OMPL (optional extra ``planner``)
``controllers``     controllers for the evaluation that need no training (IK reference, tracker, planner)
``residual``        a learned action added to a classical controller's
==================  ===========================================================================
"""
