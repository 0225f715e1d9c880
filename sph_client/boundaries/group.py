"""Mixed walls (``wall_model: auto``): several force-field surfaces applied as one."""

from __future__ import annotations


class SurfaceGroup:
    """Several :class:`Surfaces` with their own force fields, applied as one (the static walls
    of ``wall_model: auto``: repulsion only beside the dummy layers, the full force field
    elsewhere)."""

    def __init__(self, members):
        self.members = list(members)

    def apply(self, x, v, cells, fw) -> None:
        for s in self.members:
            s.apply(x, v, cells, fw)
