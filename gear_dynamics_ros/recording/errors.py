"""The one exception of the recording package."""

from __future__ import annotations

import os


class RecordingError(Exception):
    """A recording (or a message type it needs) that cannot be used: the file and what is wrong.

    ``path`` is the file concerned (None where no file is involved, e.g. a type that is
    not installed); ``problem`` says what is wrong and, where it helps, what is expected.
    """

    def __init__(self, problem: str, path: str | os.PathLike[str] | None = None):
        self.path = None if path is None else os.fspath(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}" if self.path is not None else problem)
