"""One variant's plan of one scene, judged: the bench's unit of account (what
:mod:`mgbt.bench.run` makes and :mod:`mgbt.bench.claims` sums up)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

__all__ = ["Record"]


@dataclass
class Record:
    """One variant's plan of one scene, judged."""

    scene: str
    kind: str
    hard_case: bool
    action: str
    branch: str
    success: bool
    failure: str | None
    failures: list[str]
    detail: dict
    timing_ms: dict
    excluded_points: int | None = None  # points the towel branch removed (None: it did not run)
    physics: dict | None = None  # the plan executed in MuJoCo (--judge physics | both)

    def to_dict(self) -> dict:
        return asdict(self)

    def judged(self, physics: bool) -> "Record":
        """This record with the physics verdict as its success and failure (a ``none``
        plan runs nothing: the geometric verdict stands)."""
        if not physics or self.physics is None:
            return self
        p = self.physics
        return replace(self, success=bool(p["success"]), failure=p["failure"], failures=list(p["failures"]))
