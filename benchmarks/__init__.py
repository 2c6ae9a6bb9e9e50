"""Benchmarks of the env, the IK and the learning loop: ``python -m benchmarks.<name>`` from the repository root."""
