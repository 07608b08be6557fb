"""Scripts that run a peer's own code (in its own environment) for the side-by-side tables."""
