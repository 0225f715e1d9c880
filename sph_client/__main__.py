"""``python -m sph_client``: the same program as ``sph-worker``."""

from .cli import main

main()
