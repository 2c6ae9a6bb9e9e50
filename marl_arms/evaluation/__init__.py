"""Evaluation of any controller callable: on the coal ParallelEnv (the referee) or the batched env, in millimetres,
success and collision rates, with the paper's accuracy metric beside them.

==================  ==============================================================================
``episodes``        deterministic episodes on the coal ParallelEnv and their metrics
``batched``         the same metrics on the batched env, for many more episodes per minute
``referee``         the referee's entry point for a loaded controller
``metrics``         millimetres, success and collision rates, the paper's cosine metric
``effort``          energy, effort, peak torque share and time to rest of an executed motion (dynamics)
``rendering``       matplotlib drawing of the arms; ``gif``: whole episodes as animated GIFs
``layout_stats``    how often naive joint-space motion collides in the shared work area
==================  ==============================================================================
"""


def __getattr__(name: str):
    """``from marl_arms.evaluation import evaluate, Controller, ...`` (the names of :mod:`.episodes`, the module
    this package grew from), imported on first use."""
    import importlib

    module = importlib.import_module("marl_arms.evaluation.episodes")
    try:
        return getattr(module, name)
    except AttributeError:
        raise AttributeError(f"module 'marl_arms.evaluation' has no attribute {name!r}") from None
