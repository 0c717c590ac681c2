"""``python -m ropeclean_drake.cli``."""

import sys

from . import main

sys.exit(main())
