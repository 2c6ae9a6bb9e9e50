"""One-off analyses of runs and their evaluations: ``python -m analysis.<name>`` from the repository root."""
