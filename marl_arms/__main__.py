"""``python -m marl_arms eval|export|compare ...`` (the same as the ``marl-arms`` console script)."""

import sys

from marl_arms.cli import main

sys.exit(main())
