"""``python -m grainsim``."""

import sys

from grainsim.cli import main

sys.exit(main())
