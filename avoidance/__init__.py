"""avoidance."""
