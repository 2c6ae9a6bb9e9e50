"""The safety filter: a one-step projection that never steps the arms below ``D + margin``.

==================  ============================================================================
``safe_motion``     the projection itself (how far each arm may move this step), numpy or torch
``filter``          :class:`SafetyFilter`, the filter around any controller (the deployment layer)
``obstacle_margin`` obstacles as limits: each arm's clearance, a moving obstacle's growth per step
==================  ============================================================================

The same projection runs in the batched env's loop (``safety_filter.in_loop``) and gives shield distillation its
targets (``trainers.ppo_shield``).
"""



def __getattr__(name: str):
    """``from marl_arms.safety import SafetyFilter`` (the documented import) without importing the filter's
    dependencies whenever the projection alone is needed."""
    import importlib

    module = importlib.import_module("marl_arms.safety.filter")
    try:
        return getattr(module, name)
    except AttributeError:
        raise AttributeError(f"module 'marl_arms.safety' has no attribute {name!r}") from None
