"""``python -m robust_phri``: the command line, as ``robust-phri``."""

from .applications.cli import console_main

console_main()
