"""WallGuard's application layer: the command line and the loop that ties the core together.

The core packages (``perception``, ``avoidance``, ``robot``, ``datasets``) never import
this package.
"""

__version__ = "0.1.0"
