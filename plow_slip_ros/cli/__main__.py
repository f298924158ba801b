"""``python -m plow_slip_ros.cli ARGS``: the same as ``plow-slip ARGS``."""
import sys

from plow_slip_ros.cli.main import main

sys.exit(main())
