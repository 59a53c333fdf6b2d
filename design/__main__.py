"""``python -m design``: the same as ``piezo``."""

import sys

from .cli import main

sys.exit(main())
