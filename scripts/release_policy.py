"""Packs a trained run for release: ``python scripts/release_policy.py RUN_DIR NAME [--out results/policies]``.

Writes ``<out>/<NAME>/``: the final checkpoint without optimizer state, ``config.yaml``, ``eval.json``, the ONNX
actor (``policy.onnx``) and ``smoke.json`` (see :mod:`trainers.release`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from trainers.release import release


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", type=Path, help="run folder (its latest checkpoint is released)")
    p.add_argument("name", help="release name, e.g. main_mappo_reach")
    p.add_argument("--out", type=Path, default=Path("results/policies"), help="parent folder (results/policies)")
    args = p.parse_args(argv)
    try:
        out = release(args.run, args.out / args.name)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    sizes = ", ".join(f"{f.name} {f.stat().st_size / 1024:.0f} kB" for f in sorted(out.iterdir()))
    print(f"released {args.run} as {out}: {sizes}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
