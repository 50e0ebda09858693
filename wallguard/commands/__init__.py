"""One module per ``wallguard`` sub-command; each defines ``register(subparsers)``.

A handler is set with ``parser.set_defaults(handler=run)``; ``run(args) -> int`` imports
what it needs lazily.
"""
