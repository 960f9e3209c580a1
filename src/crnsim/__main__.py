"""``python -m crnsim``: the command line."""

from crnsim.cli import main

main()
