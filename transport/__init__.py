"""The Zenoh transport shared by the agent and the supervisor: every ``zenoh`` call lives here.

``protocol`` stays free of Zenoh; ``agent`` and ``supervisor`` import this package, never
each other.
"""
