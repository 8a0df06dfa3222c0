"""A paper-against-us table: one row per figure a paper prints, with the paper's value, ours
(computed from the runs), the tolerance we judge by, the verdict that follows from them, and where
they disagree, the physical reason found. Every experiment report carries one."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class PaperRow:
    figure: str  # what is compared, with its unit
    paper: str  # the paper's value as printed (or its claim)
    ours: str  # ours, formatted, from the runs
    tolerance: str  # the rule the verdict follows
    agrees: bool | None  # None: not comparable (the reason says why)
    reason: str = ""  # where it disagrees (or cannot be compared): the physics found

    def as_json(self) -> dict[str, Any]:
        return {"figure": self.figure, "paper": self.paper, "ours": self.ours, "tolerance": self.tolerance,
                "agrees": self.agrees, "reason": self.reason}


def compare(figure: str, paper: float, ours: float, rule: str, ok: Callable[[float, float], bool],
            fmt: str = "{:.3g}", reason: str = "", settled: bool = True, doubt: str = "",
            marginal: str = "") -> PaperRow:
    """A numeric row; NaN or an unsettled value of ours is never 'agrees' and says why. ``marginal``:
    why a settled value is not to be read to its digits (shown beside it, the verdict still computed)."""
    if not math.isfinite(ours):
        return PaperRow(figure, fmt.format(paper), "not measured", rule, False, doubt or reason)
    if not settled:
        return PaperRow(figure, fmt.format(paper), f"{fmt.format(ours)} (not settled)", rule, False,
                        doubt or reason)
    agrees = bool(ok(paper, ours))
    shown = f"{fmt.format(ours)} (marginal)" if marginal else fmt.format(ours)
    why = "; ".join(w for w in (marginal, "" if agrees else reason) if w)
    return PaperRow(figure, fmt.format(paper), shown, rule, agrees, why)


def within(tol: float) -> Callable[[float, float], bool]:
    return lambda paper, ours: abs(ours - paper) <= tol


def at_most(factor: float = 1.0) -> Callable[[float, float], bool]:
    return lambda paper, ours: ours <= factor * paper


def markdown(rows: Sequence[PaperRow], title: str = "Against the paper") -> str:
    lines = [f"## {title}", "", "| figure | paper | ours | tolerance | agrees | why not |", "|---|---|---|---|---|---|"]
    for r in rows:
        verdict = "n/a" if r.agrees is None else ("**yes**" if r.agrees else "**no**")
        lines.append(f"| {r.figure} | {r.paper} | {r.ours} | {r.tolerance} | {verdict} | {r.reason} |")
    n = sum(r.agrees is True for r in rows)
    lines += ["", f"{n} of {sum(r.agrees is not None for r in rows)} comparable figures agree."]
    return "\n".join(lines) + "\n"
