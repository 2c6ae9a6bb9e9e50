"""``python -m marl_arms eval|export|compare ...``: runs the installed ``marl-arms`` console script.

The command lives with the trainers (``trainers.cli``: it loads trained runs); this environment library does not
import them, it looks the command up in the package's entry points.
"""

import sys
from importlib.metadata import entry_points

(script,) = entry_points(group="console_scripts", name="marl-arms")
sys.exit(script.load()())
