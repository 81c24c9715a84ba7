"""The single error type of the data layer: one line naming the file and the field."""

from __future__ import annotations


class ScenarioError(ValueError):
    """A scenario that cannot be read or driven. `str(e)` is `PATH: FIELD: reason`, one line."""

    def __init__(self, path: str, field: str, reason: str) -> None:
        self.path = str(path)
        self.field = field
        self.reason = " ".join(str(reason).split())
        super().__init__(f"{self.path}: {field}: {self.reason}" if field else f"{self.path}: {self.reason}")
