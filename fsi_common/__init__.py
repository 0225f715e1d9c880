"""Pieces shared by the packages of fsi-cosim that belong to none of them.

This package sits at the bottom of the import graph beside :mod:`protocol`: it imports no
other package of the project. The workers (:mod:`sph_client`, :mod:`lbm_worker`) and the server
(:mod:`mbs_server`) may import it; it never imports them.
"""
