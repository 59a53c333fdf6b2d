"""``python -m design``: the same as ``piezo``."""

from design.cli import console_main

console_main()
