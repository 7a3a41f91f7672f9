"""``python -m aicosim``: the ``aicosim`` command of this tree (aicosim.cli.console_main)."""
from aicosim.cli import console_main

console_main()
