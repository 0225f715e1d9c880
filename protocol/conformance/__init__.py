"""The protocol conformance suite: a pytest plugin (:mod:`.plugin`) that drives any worker or
server program through the SPEC's scripted runs and bad inputs (README, "Testing your own peer")."""
