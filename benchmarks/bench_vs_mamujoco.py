"""The ParallelEnv against the nearest peer, MaMuJoCo's "Reacher 2x1" (two agents, MuJoCo physics), alternated.

Both are stepped under uniform random actions in one process each, resets included, for ``--seconds`` per run; the
runs alternate (ours, the peer's, ours, ...) ``--repeats`` times, since a shared machine's speed drifts, and the
medians and their ratio are printed. The peer runs in another Python that has Gymnasium-Robotics and MuJoCo
(``--peer-python``; they are not dependencies of this project), e.g. a venv made with

    python -m venv /tmp/mamujoco-venv
    /tmp/mamujoco-venv/bin/pip install gymnasium-robotics==1.4.2 mujoco==4.0.1 pettingzoo==1.28.0

    python -m benchmarks.bench_vs_mamujoco --peer-python /tmp/mamujoco-venv/bin/python [--seconds 3] [--repeats 5]
        [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess

from benchmarks.bench_env import parallel_env_rate

PEER = """
import contextlib, io, sys, time, warnings
warnings.filterwarnings("ignore")
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    from gymnasium_robotics import mamujoco_v1
env = mamujoco_v1.parallel_env("Reacher", "2x1")
env.reset(seed=0)
actions = {a: env.action_space(a).sample() for a in env.agents}
seconds, n, start = float(sys.argv[1]), 0, time.perf_counter()
while time.perf_counter() - start < seconds:
    _, _, term, trunc, _ = env.step(actions)
    n += 1
    if any(term.values()) or any(trunc.values()):
        env.reset()
print(n / (time.perf_counter() - start))
"""
"""The peer's timed loop (the same as ours: one env, resets included)."""


def peer_rate(python: str, seconds: float) -> float:
    """env-steps/s of MaMuJoCo Reacher-2x1 run by ``python`` for ``seconds``.

    Raises:
        RuntimeError: naming ``python`` when it cannot run the peer (e.g. no Gymnasium-Robotics).
    """
    done = subprocess.run([python, "-c", PEER, str(seconds)], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        why = done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"exit status {done.returncode}"
        raise RuntimeError(f"--peer-python {python} could not run MaMuJoCo (install gymnasium-robotics and mujoco "
                           f"into it): {why}")
    return float(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--peer-python", required=True, help="a Python with gymnasium-robotics and mujoco")
    parser.add_argument("--seconds", type=float, default=3.0, help="length of one timed run of each")
    parser.add_argument("--repeats", type=int, default=5, help="alternated runs of each; medians are reported")
    parser.add_argument("--json", action="store_true", help="print one flat JSON object")
    args = parser.parse_args()
    ours, peer = [], []
    for k in range(args.repeats):
        ours.append(parallel_env_rate(args.seconds, seed=k))
        peer.append(peer_rate(args.peer_python, args.seconds))
    figures = {"parallel_env_steps_per_s": statistics.median(ours),
               "mamujoco_reacher_2x1_steps_per_s": statistics.median(peer)}
    figures["ratio"] = figures["parallel_env_steps_per_s"] / figures["mamujoco_reacher_2x1_steps_per_s"]
    if args.json:
        print(json.dumps(figures))
        return
    print(f"ParallelEnv (no obstacles)   {figures['parallel_env_steps_per_s']:,.0f} env-steps/s  "
          f"(runs: {', '.join(f'{r:,.0f}' for r in ours)})")
    print(f"MaMuJoCo Reacher-2x1         {figures['mamujoco_reacher_2x1_steps_per_s']:,.0f} env-steps/s  "
          f"(runs: {', '.join(f'{r:,.0f}' for r in peer)})")
    print(f"ratio                        {figures['ratio']:.2f}x")


if __name__ == "__main__":
    main()
