"""A sweep's grid: the injected vision errors x clearances x seeds, the trial each
combination is, and the CLI syntax of value lists (`start:stop:step` and comma lists)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

from jigsawbot.errors import ConfigError

MAX_TRIALS = 100_000
"""Grids with more trials than this are refused unless the caller forces them (`--force`)."""

HARD_MAX_VALUES = 10_000_000
"""No value list may expand to more values than this, forced or not (it would not fit in memory)."""


MAX_ROT_ERROR_DEG = 180.0
"""Injected rotation errors are within +-180 deg: a larger turn is one of these."""

MAX_TRANS_ERROR_MM = 80.0
"""Injected translation errors are at most this: the smallest distance from the work
area (where the pieces lie and every target is) to the table's edge, 100 mm in the
two-piece cell and 80 mm in every `config_for_grid` cell, so that no error moves a piece
off the table (a test checks it against the cells)."""


def check_injected_errors(rot_deg: float, trans_mm: float, rot_name: str = "--rot-error", trans_name: str = "--trans-error") -> None:
    """`ConfigError` naming the option for an injected error the cell cannot hold."""
    if not math.isfinite(rot_deg) or abs(rot_deg) > MAX_ROT_ERROR_DEG:
        raise ConfigError(f"{rot_name} {rot_deg:g}: an injected rotation error must be within +-{MAX_ROT_ERROR_DEG:g} deg")
    if not math.isfinite(trans_mm) or not 0 <= trans_mm <= MAX_TRANS_ERROR_MM:
        raise ConfigError(
            f"{trans_name} {trans_mm:g}: an injected translation error must be 0 to {MAX_TRANS_ERROR_MM:g} mm "
            "(a larger one could move the piece off the table)"
        )


def _fmt(x: float | None) -> str:
    if x is None:
        return "default"
    x = round(float(x), 9) + 0.0  # +0.0 turns -0.0 into 0.0
    return format(x, ".9g")


def trial_key(rot_error_deg: float, trans_error_mm: float, clearance_mm: float | None, seed: int) -> str:
    """The stable identity of a trial: its grid cell and its seed (the same key in any
    sweep means the same assembly)."""
    return f"rot={_fmt(rot_error_deg)};trans={_fmt(trans_error_mm)};clr={_fmt(clearance_mm)};seed={int(seed)}"


@dataclass(frozen=True)
class TrialSpec:
    """One trial: the errors injected into the vision solution, the puzzle clearance and
    the seed of the cell and puzzle.

    rot_error_deg: rotation error added to the match (eq. 25), degrees; trans_error_mm:
    magnitude of the translation error added, mm (its direction is the trial's to draw
    from the seed); clearance_mm: the puzzle's fit clearance, mm, None for the cell's
    default; trial: index of the seed within the cell; seed: the random seed; run_dir:
    a folder for the run's own files when the sweep keeps them (not part of the key)."""

    rot_error_deg: float
    trans_error_mm: float
    clearance_mm: float | None
    trial: int
    seed: int
    run_dir: str | None = field(default=None, compare=False)

    @property
    def key(self) -> str:
        return trial_key(self.rot_error_deg, self.trans_error_mm, self.clearance_mm, self.seed)


@dataclass(frozen=True)
class Grid:
    """A sweep's grid: every combination of rotation error, translation error and
    clearance, each with `trials` seeds `seed_base, seed_base + 1, ...` (the same seeds
    in every cell, so cells differ only by the injected error)."""

    rot_errors_deg: tuple[float, ...]
    trans_errors_mm: tuple[float, ...] = (0.0,)
    clearances_mm: tuple[float | None, ...] = (None,)
    trials: int = 20
    seed_base: int = 0

    def __post_init__(self):
        for name in ("rot_errors_deg", "trans_errors_mm", "clearances_mm"):
            values = tuple(getattr(self, name))
            object.__setattr__(self, name, values)
            if not values:
                raise ConfigError(f"grid {name} is empty; give at least one value")
            if any(v is not None and not math.isfinite(v) for v in values):
                raise ConfigError(f"grid {name} = {values} holds a value that is not a finite number")
            if len(set(values)) != len(values):
                raise ConfigError(f"grid {name} = {values} repeats a value")
        if any(v is not None and v < 0 for v in self.clearances_mm):
            raise ConfigError("clearances must be >= 0 mm")
        for rot in self.rot_errors_deg:
            check_injected_errors(rot, 0.0, rot_name="--rot-errors")
        for trans in self.trans_errors_mm:
            check_injected_errors(0.0, trans, trans_name="--trans-errors")
        if self.trials < 1:
            raise ConfigError(f"trials must be >= 1, got {self.trials}")

    @property
    def n_trials(self) -> int:
        return len(self.rot_errors_deg) * len(self.trans_errors_mm) * len(self.clearances_mm) * self.trials

    def describe(self) -> str:
        """The grid's size in words, e.g. '13 rotation x 2 translation errors x 1 clearance x 6 seeds = 156 trials'."""
        return (
            f"{len(self.rot_errors_deg)} rotation x {len(self.trans_errors_mm)} translation errors x "
            f"{len(self.clearances_mm)} clearance(s) x {self.trials} seed(s) = {self.n_trials} trials"
        )

    def check_size(self, limit: int | None = MAX_TRIALS) -> None:
        """Raise `ConfigError` when the grid has more than `limit` trials (None: no limit)."""
        if limit is not None and self.n_trials > limit:
            raise ConfigError(
                f"the grid has {self.n_trials} trials ({self.describe()}), more than the limit of {limit}; "
                "use a coarser grid or fewer --trials, or pass --force to run it anyway"
            )

    def specs(self) -> list[TrialSpec]:
        """All trials, seed-major: the first seed of every cell, then the second, ... so
        a sweep stopped early has covered the whole grid with fewer seeds."""
        return [
            TrialSpec(rot, trans, clr, i, self.seed_base + i)
            for i in range(self.trials)
            for clr in self.clearances_mm
            for trans in self.trans_errors_mm
            for rot in self.rot_errors_deg
        ]

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: Mapping) -> Grid:
        return cls(
            rot_errors_deg=tuple(d["rot_errors_deg"]),
            trans_errors_mm=tuple(d.get("trans_errors_mm", (0.0,))),
            clearances_mm=tuple(d.get("clearances_mm", (None,))),
            trials=int(d.get("trials", 1)),
            seed_base=int(d.get("seed_base", 0)),
        )


def parse_values(text: str, name: str = "values", max_values: int | None = MAX_TRIALS) -> tuple[float, ...]:
    """Parse a CLI list of values: comma-separated numbers and `start:stop:step` ranges
    (stop included when it lands on the grid, within 1e-9 of a step), e.g. "0:6:0.5",
    "0,1,2.5", "0:2:1,4.6". Values are rounded to 9 decimals, sorted and unique.

    Raises `ConfigError` for anything that is not a finite number, and for a list of more
    than `max_values` values (None: up to `HARD_MAX_VALUES`), before expanding it."""
    values: list[float] = []
    limit = HARD_MAX_VALUES if max_values is None else min(max_values, HARD_MAX_VALUES)
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        parts = item.split(":")
        try:
            nums = [float(p) for p in parts]
        except ValueError:
            raise ConfigError(f"{name}: {item!r} is not a number or a start:stop:step range") from None
        if not all(math.isfinite(n) for n in nums):
            raise ConfigError(f"{name}: {item!r} is not a finite number (nan and inf are not grid values)")
        if len(nums) == 1:
            values.append(nums[0])
        elif len(nums) == 3:
            start, stop, step = nums
            if step <= 0:
                raise ConfigError(f"{name}: step of {item!r} must be > 0")
            if stop < start:
                raise ConfigError(f"{name}: stop of {item!r} is below its start")
            count = int(math.floor((stop - start) / step + 1e-9)) + 1
            if len(values) + count > limit:
                more = "" if max_values is None or limit == HARD_MAX_VALUES else "; pass --force to allow up to %d" % HARD_MAX_VALUES
                raise ConfigError(f"{name}: {item!r} gives {count} values, more than the limit of {limit}{more}")
            values.extend(start + i * step for i in range(count))
        else:
            raise ConfigError(f"{name}: {item!r} should be a number or start:stop:step")
    if not values:
        raise ConfigError(f"{name}: no values in {text!r}")
    return tuple(sorted({round(v, 9) + 0.0 for v in values}))
