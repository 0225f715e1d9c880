"""pytest plugin (registered by the package): options of the conformance suite."""
