"""The assembly log: phases with their outcomes, named contact events and the
controller's own findings (elbow hits, rotation removed, why it gave up)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass
class PhaseRecord:
    name: str
    start_s: float
    end_s: float = float("nan")
    outcome: str = "running"
    detail: dict = field(default_factory=dict)


@dataclass
class AssemblyLog:
    phases: list[PhaseRecord] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)
    contact_points: dict[str, list[float]] = field(default_factory=dict)
    elbow_hit: str | None = None
    rotation_error_removed: bool | None = None
    rotation_removed_rad: float = 0.0
    failure_reason: str | None = None
    message: str = ""

    def to_dict(self) -> dict:
        return {
            "phases": [
                {"name": p.name, "start_s": p.start_s, "end_s": p.end_s, "outcome": p.outcome, **({"detail": p.detail} if p.detail else {})}
                for p in self.phases
            ],
            "events": self.events,
            "contact_points_m": self.contact_points,
            "elbow_hit": self.elbow_hit,
            "rotation_error_removed": self.rotation_error_removed,
            "rotation_removed_deg": math.degrees(self.rotation_removed_rad),
            "failure_reason": self.failure_reason,
            "message": self.message,
        }
