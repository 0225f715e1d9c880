"""Pieces shared by the packages of fsi-cosim that belong to none of them.

This package sits just above :mod:`protocol` in the import graph (docs/architecture.md,
"Layers"): it may import :mod:`protocol` (the fake-server messages are protocol messages) and
no other package of the project. The workers (:mod:`sph_client`, :mod:`lbm_worker`) and the
server (:mod:`mbs_server`) may import it; it never imports them.
"""
