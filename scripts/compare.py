"""MAPPO vs IPPO vs the joint policy over seeds on one env-step budget; writes ``results/`` (see trainers/compare.py).

    python scripts/compare.py [--quick] [--trainers mappo ippo joint] [--seeds 5] [--task reach|track]
        [--num-envs N] [--iterations I] [--eval-episodes 1000] [--with-ik] [--fk-model PATH] [--out results]

Also ``marl-arms compare ...``.
"""

from __future__ import annotations

import sys

from trainers.compare import main

if __name__ == "__main__":
    sys.exit(main())
