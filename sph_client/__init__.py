"""fsi-cosim SPH worker: the fluid process (protocol worker role)."""

__version__ = "0.1.0"
