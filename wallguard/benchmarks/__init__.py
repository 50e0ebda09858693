"""One module per ``wallguard bench`` target; each defines ``register(subparsers)``.

Benchmarks print a table and, with ``--json FILE``, write their figures. They are never
run as timed unit tests.
"""
