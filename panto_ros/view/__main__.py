"""``python -m panto_ros.view``: the same as ``panto view``."""
import sys

from panto_ros.view.server import run

sys.exit(run())
