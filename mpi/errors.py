"""The MPI's exceptions: each names what is wrong."""

from __future__ import annotations


class InvalidObject(ValueError):
    """An object that breaks a rule of MPI.md section 1; `field` and `rule` say which.

    Args:
        field: the object's field at fault (``"c_id"``, ``"pose_err[3]"``, ...).
        rule: the rule it breaks, in words.
        value: the offending value (kept for logging).
    """

    def __init__(self, field: str, rule: str, value: object = None) -> None:
        self.field = field
        self.rule = rule
        self.value = value
        super().__init__(f"{field}: {rule} (got {value!r})")

    @property
    def reason(self) -> str:
        """A short, countable key: the field without its index, e.g. ``"pose_err"``."""
        return self.field.split("[", 1)[0]


class InvalidSettings(ValueError):
    """A fusion setting that is unknown or has the wrong type or range."""
