"""The hierarchical generator: reference search, short-range style transfer, long-range interpolation."""
