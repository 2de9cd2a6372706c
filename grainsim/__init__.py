"""grainsim package."""
