"""The safety layer after the impedance model (see ``contract`` for its interface)."""
