"""fsi-cosim lattice Boltzmann worker: the immersed-boundary LB reference fluid (D2Q9 BGK with
Noble-Torczynski partially saturated cells and Holdych's solid operator)."""

__version__ = "0.1.0"
