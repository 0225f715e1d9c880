"""``python -m mbs_server``: the same program as ``mbs-server``."""

from .cli import main

main()
