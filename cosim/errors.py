"""The one exception type of the masters (also importable as ``cosim.fmu.CosimError``)."""


class CosimError(RuntimeError):
    """A co-simulation that cannot go on; the message is one line for the user.

    Whitespace in the message (a newline from a parser's message, from a
    hostile name) is collapsed, so that the message stays one line.
    """

    def __init__(self, message: object = ""):
        super().__init__(" ".join(str(message).split()))
