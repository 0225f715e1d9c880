"""fsi-cosim MBS server: the multibody process that owns the clock (protocol server role)."""

__version__ = "0.1.0"
