"""Variables of a 2-time-slice DBN: named discrete states and a role."""

from __future__ import annotations

import enum
from dataclasses import dataclass

PREVIOUS_SLICE_SUFFIX = "[t-1]"


class Role(enum.Enum):
    """What a variable is to the filter: inferred, set by the agent, or measured."""

    HIDDEN = "hidden"
    CONTROL = "control"
    EVIDENCE = "evidence"


@dataclass(frozen=True)
class Variable:
    """A discrete variable with named states.

    Parameters
    ----------
    name:
        Unique name; must not contain ``[``.
    states:
        State names, in index order (state ``i`` of the variable is ``states[i]``).
    role:
        :class:`Role` of the variable.
    """

    name: str
    states: tuple[str, ...]
    role: Role = Role.HIDDEN

    def __post_init__(self) -> None:
        if not self.name or "[" in self.name or "]" in self.name:
            raise ValueError(f"variable name must be non-empty without brackets, got {self.name!r}")
        if len(self.states) < 1:
            raise ValueError(f"variable {self.name!r} needs at least one state")
        if len(set(self.states)) != len(self.states):
            raise ValueError(f"variable {self.name!r} has repeated state names {self.states!r}")
        if not isinstance(self.role, Role):
            raise ValueError(f"variable {self.name!r}: role must be a Role, got {self.role!r}")

    @property
    def cardinality(self) -> int:
        return len(self.states)

    def state_index(self, state: int | str) -> int:
        """Index of ``state``, given as an index or a state name."""
        if isinstance(state, str):
            try:
                return self.states.index(state)
            except ValueError:
                shown = ", ".join(self.states[:6]) + (", ..." if len(self.states) > 6 else "")
                raise ValueError(
                    f"{state!r} is not a state of {self.name!r} (states: {shown})"
                ) from None
        index = int(state)
        if not 0 <= index < self.cardinality:
            raise ValueError(
                f"state index {state!r} of {self.name!r} is outside 0..{self.cardinality - 1}"
            )
        return index


def previous(name: str) -> str:
    """Reference to variable ``name`` in the previous time slice (a parent in B->)."""
    return name + PREVIOUS_SLICE_SUFFIX


def split_reference(reference: str) -> tuple[str, int]:
    """``"X[t-1]" -> ("X", 1)``, ``"X" -> ("X", 0)``: variable name and lag."""
    if reference.endswith(PREVIOUS_SLICE_SUFFIX):
        return reference[: -len(PREVIOUS_SLICE_SUFFIX)], 1
    return reference, 0
