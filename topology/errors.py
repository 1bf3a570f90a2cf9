"""The one error a bad topology raises: its message is a single line naming the offending item."""


class TopologyError(ValueError):
    """A topology file, built-in name or override that cannot be run as given."""

    def __init__(self, message: str) -> None:
        # The CLI prints this verbatim on one line, so fold any newline a caller let through.
        super().__init__(" ".join(message.split()))
