"""etcnet protocol layer: the maths, the agent core, the wire format.

Pure numpy/scipy/msgpack: no zenoh, no I/O. ``agent`` and ``supervisor``
both build on this package and on nothing of each other.
"""

__version__ = "0.1.0"
