"""Typed errors. Each rejection says what was wrong, by how much, and what is allowed (Ruckig).

`InvalidInput` is for input that breaks the format or its bounds (a machine file, a profile); it
lists every located issue at once. `Unreachable` is a force the gondola cannot point at the pilot.
`Infeasible` is a valid profile that this machine cannot fly; it carries every `Violation`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return repr(value)


@dataclass(frozen=True)
class Issue:
    """One located problem in an input: where (field path or line), the value, the rule broken."""

    field: str
    value: object
    rule: str

    def __str__(self) -> str:
        shown = "" if self.value is None else f" = {_fmt(self.value)}"
        return f"{self.field}{shown}: {self.rule}"

    def to_dict(self) -> dict:
        value = self.value
        if isinstance(value, float) and not math.isfinite(value):
            value = str(value)
        return {"field": self.field, "value": value, "rule": self.rule}


class InvalidInput(ValueError):
    """An input file or body that does not validate; `issues` lists every problem found."""

    def __init__(self, source: str, issues: list[Issue]) -> None:
        self.source = source
        self.issues = list(issues)
        lines = "\n".join(f"  {issue}" for issue in self.issues)
        super().__init__(f"{source} is invalid ({len(self.issues)} problem(s)):\n{lines}")


class Unreachable(ValueError):
    """A wanted force component outside what the gimbals can give for this arm state."""

    def __init__(
        self,
        quantity: str,
        wanted: float,
        reachable: tuple[float, float],
        *,
        index: tuple[int, ...] = (),
    ) -> None:
        self.quantity = quantity
        self.wanted = wanted
        self.reachable = reachable
        self.index = index
        """Position of the first unreachable sample when the request was an array."""
        lo, hi = reachable
        super().__init__(
            f"{quantity} = {wanted:.6g} G cannot be reached here: the reachable range is "
            f"[{lo:.6g}, {hi:.6g}] G"
        )


@dataclass(frozen=True)
class Violation:
    """One reason a plan cannot be flown: where (segment, time), what, how much, the limit."""

    quantity: str
    value: float
    limit: float
    t: float
    segment: int
    axis: str | None = None
    detail: str = ""

    def __str__(self) -> str:
        where = f"segment {self.segment}" if self.segment >= 0 else "outside the profile"
        what = f"{self.axis} {self.quantity}" if self.axis else self.quantity
        text = (
            f"{where}, t = {self.t:.3f} s: {what} {_fmt(self.value)} exceeds the limit "
            f"{_fmt(self.limit)}"
        )
        return f"{text} ({self.detail})" if self.detail else text

    def to_dict(self) -> dict:
        return asdict(self)


class Infeasible(ValueError):
    """A profile the machine cannot fly. Nothing has moved; `violations` says why."""

    def __init__(self, violations: list[Violation]) -> None:
        self.violations = list(violations)
        lines = "\n".join(f"  {v}" for v in self.violations)
        super().__init__(
            f"the profile cannot be flown ({len(self.violations)} violation(s)):\n{lines}"
        )
