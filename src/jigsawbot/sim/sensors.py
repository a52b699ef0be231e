"""The finger strain-gauge sensor model (paper Section 2.3 and Section 5).

A reading of one finger is made from the true force the environment exerts on the
finger, in the gripper frame, channels (tip, side, pitch) = (+z, y, x), in this order:

1. gripper nails: side and pitch amplified mechanically by 50 %;
2. cross-coupling: each channel picks up 5-10 % of the others (fixed per sensor, seeded);
3. strain-gauge noise, 0.15 N standard deviation (fresh per reading, seeded);
4. the look-up table: x2 for small forces (|f| <= `lut_knee_n`), slope 1 beyond, which
   doubles the noise to the paper's 0.30 N;
5. a constant offset per channel (fixed per sensor, seeded) the controller must remove;
6. quantisation to the sensor's low resolution, then clipping to its +-100 N range.

So a small force f on the tip channel reads about 2 f + offset, and on the side and
pitch channels about 3 f + offset (x2 table, x1.5 nails); a real controller knows these
nominal gains from the sensor's data sheet (`nominal_gain`). The pinch force of a grasp
shows on the pitch channel: the handle pushes finger 0 toward -x and finger 1 toward
+x, so before gain and offset finger 0 reads -F and finger 1 +F.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jigsawbot.errors import ConfigError


@dataclass(frozen=True)
class SensorModel:
    """Figures of the IBM 7565 finger sensors as the paper gives them (N unless stated)."""

    range_n: float = 100.0  # paper 2.3: range 0-100 N (sign-preserving, so +-100 N)
    resolution_n: float = 0.2  # choice: "low resolution"; one step of the reading
    raw_noise_std_n: float = 0.15  # paper 2.3: noise before the look-up-table change
    lut_gain: float = 2.0  # paper 2.3: "100 % amplification for small forces"
    lut_knee_n: float = 20.0  # choice: the table amplifies |f| up to here, slope 1 beyond
    nail_gain: float = 1.5  # paper 2.3: nails give 50 % pitch and side force amplification
    coupling_min: float = 0.05  # paper 5: cross-coupling 5 to 10 %
    coupling_max: float = 0.10
    offset_std_n: float = 1.5  # choice: constant offset per channel, drawn from the seed

    def __post_init__(self):
        for name in ("range_n", "resolution_n", "lut_gain", "lut_knee_n", "nail_gain"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"SensorModel.{name} must be positive, got {value!r}")
        for name in ("raw_noise_std_n", "offset_std_n", "coupling_min", "coupling_max"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"SensorModel.{name} must be >= 0, got {value!r}")
        if self.coupling_min > self.coupling_max or self.coupling_max >= 0.5:
            raise ConfigError(
                f"SensorModel: need 0 <= coupling_min={self.coupling_min} <= coupling_max={self.coupling_max} < 0.5"
            )

    @property
    def noise_std_n(self) -> float:
        """Noise of a small-force reading: raw noise times the look-up-table gain (0.30 N)."""
        return self.raw_noise_std_n * self.lut_gain

    def nominal_gain(self) -> np.ndarray:
        """Small-force gain per channel (tip, side, pitch): table gain times nail gain."""
        return self.lut_gain * np.array([1.0, self.nail_gain, self.nail_gain])

    def draw(self, rng: np.random.Generator, fingers: int = 2) -> "SensorUnit":
        """A sensor set with its fixed per-sensor offsets and cross-coupling drawn from `rng`."""
        coupling = np.empty((fingers, 3, 3))
        for i in range(fingers):
            c = rng.uniform(self.coupling_min, self.coupling_max, size=(3, 3)) * rng.choice([-1.0, 1.0], size=(3, 3))
            np.fill_diagonal(c, 1.0)
            coupling[i] = c
        offsets = rng.normal(0.0, self.offset_std_n, size=(fingers, 3))
        return SensorUnit(self, coupling, offsets, rng)


NOISE_BLOCK_READINGS = 512
"""Readings' worth of noise drawn from the generator at a time (the same stream, in the
same order, as one draw per reading: only the number of calls changes)."""


class SensorUnit:
    """A drawn sensor set: `model` plus fixed `coupling` (fingers, 3, 3) and `offsets_n`
    (fingers, 3), with its own generator for the per-reading noise."""

    def __init__(self, model: SensorModel, coupling: np.ndarray, offsets_n: np.ndarray, rng: np.random.Generator):
        self.model = model
        self.coupling = coupling
        self.offsets_n = offsets_n
        self._rng = rng
        mech = np.array([1.0, model.nail_gain, model.nail_gain])
        coupled = coupling * mech[None, None, :]  # coupling @ diag(mech)
        # As plain floats for `reading_list`, one row per (finger, channel).
        self._rows = [tuple(row) for row in coupled.reshape(-1, 3).tolist()]
        self._offsets = offsets_n.ravel().tolist()
        self._noise: list[float] = []
        self._noise_at = 0

    def _refill_noise(self) -> None:
        """The next `NOISE_BLOCK_READINGS` readings' noise, six values a reading."""
        self._noise = self._rng.normal(0.0, self.model.raw_noise_std_n, size=6 * NOISE_BLOCK_READINGS).tolist()
        self._noise_at = 0

    def reading(self, true_n: np.ndarray) -> np.ndarray:
        """Raw readings (fingers, 3) from true forces (fingers, 3), channels tip, side, pitch."""
        true_n = np.asarray(true_n, float)
        if true_n.shape != (2, 3):
            raise ValueError(f"true forces must have shape (2, 3), got {true_n.shape}")
        return np.array(self.reading_list(true_n.ravel().tolist())).reshape(2, 3)

    def reading_list(self, true6: list[float]) -> list[float]:
        """`reading` on plain floats, both fingers' (tip, side, pitch) in one list of six.
        Scalar code: it runs every control tick, and numpy's per-call overhead on (2, 3)
        arrays costs several times the arithmetic of six channels."""
        m = self.model
        if self._noise_at + 6 > len(self._noise):
            self._refill_noise()
        i = self._noise_at
        self._noise_at = i + 6
        noise = self._noise
        gain, knee, res, top = m.lut_gain, m.lut_knee_n, m.resolution_n, m.range_n
        inv_res = 1.0 / res
        out = []
        for j in range(6):
            base = j - j % 3
            c0, c1, c2 = self._rows[j]
            # nails' gain, then cross-coupling, then the strain gauge's noise
            f = c0 * true6[base] + c1 * true6[base + 1] + c2 * true6[base + 2] + noise[i + j]
            a = abs(f)
            r = math.copysign(gain * a - (gain - 1.0) * (a - knee if a > knee else 0.0), f) + self._offsets[j]
            x = r * inv_res
            if math.isfinite(x):
                r = round(x) * res  # round half to even, as numpy's rint
            out.append(min(max(r, -top), top))
        return out
