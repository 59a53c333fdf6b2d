"""``python -m design``: the same as ``piezo``."""

import sys

from design.cli import main

sys.exit(main())
