"""Matchers (MPI.md 2.4): which of the sorted candidates an input fuses with.

A matcher gets f_sort's priority groups and a function that attempts one fusion. Write a new strategy as
a subclass of `Matcher`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Sequence

from mpi.fusion import Fusion
from mpi.objects import FusedObject

Attempt = Callable[[FusedObject], "Fusion | None"]


class Matcher(ABC):
    """The interface: choose at most one fusion."""

    name: str = ""

    @abstractmethod
    def match(self, groups: Iterable[Sequence[FusedObject]], attempt: Attempt) -> Fusion | None:
        """Returns the chosen fusion, or None when the input fuses with nothing."""


class FirstMatch(Matcher):
    """The paper: the first candidate, in f_sort order, that can fuse."""

    name = "first"

    def match(self, groups: Iterable[Sequence[FusedObject]], attempt: Attempt) -> Fusion | None:
        for group in groups:
            for c in group:
                f = attempt(c)
                if f is not None:
                    return f
        return None


class BestMatch(Matcher):
    """MPI.md 2.4 [decision]: within the first priority group that holds any fusable candidate, the one
    with the smallest normalised distance; ties go to the earlier one in set order."""

    name = "best"

    def match(self, groups: Iterable[Sequence[FusedObject]], attempt: Attempt) -> Fusion | None:
        for group in groups:
            best: Fusion | None = None
            for c in group:
                f = attempt(c)
                if f is not None and (best is None or f.distance < best.distance):
                    best = f
            if best is not None:
                return best
        return None


MATCHERS: dict[str, type[Matcher]] = {"first": FirstMatch, "best": BestMatch}
