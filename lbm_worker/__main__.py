"""``python -m lbm_worker``: the same program as ``lbm-worker``."""

from .cli import main

main()
