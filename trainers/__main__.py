"""``python -m trainers eval|export|compare ...`` (the ``marl-arms`` console script)."""

import sys

from trainers.cli import main

sys.exit(main())
