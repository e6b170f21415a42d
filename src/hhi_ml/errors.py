"""One exception type for everything a user can get wrong.

The CLI prints an :class:`HhiError` as a single line (``hhi-ml: error: …``) and exits 2;
anything else is a bug and keeps its traceback.
"""


class HhiError(Exception):
    """A problem with the user's input, data or configuration, stated in one line."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))
