"""``python -m robust_phri``: the command line, as ``robust-phri``."""

from .cli import console_main

console_main()
