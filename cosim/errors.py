"""The one exception type of the masters (also importable as ``cosim.fmu.CosimError``)."""


class CosimError(RuntimeError):
    """A co-simulation that cannot go on; the message is one line for the user."""
