"""Sensor noise on the policy's observation: the IMU and the joint encoders.

``sensor_noise=SensorNoise(gyro=0.05, gravity=0.02, joint_pos=0.005, joint_vel=0.1)`` (or a
mapping of those fields; every env takes it, default off = the exact observation, bit for
bit) adds zero-mean Gaussian noise, the standard deviations in the sensors' units, to the
observation's ``torso_gyro`` [rad/s], ``gravity_in_torso`` [-], ``joint_pos`` [rad] and
``joint_vel`` [rad/s] parts, independently per env, control step and channel; ``heading``
[rad] goes on TulipWalk-v1's ``heading_error`` part (``observe_heading``), channel
:data:`HEADING_CHANNEL`. Only the
observation is noisy: the scripted baseline under the policy (the gait controller, the get-up
routine) reads the exact sensors, so the zero-action trajectory is the same with noise on
or off.

The noise must be the same for env i of the vector env and the single env seeded ``s + i``
without a Python loop over the envs at every step, so it comes from a counter-based
generator: at every reset each env draws one 63-bit key from its own generator (the reset's
last draw, after the domain randomization); the noise of (env, step, channel) is then a pure
function of (key, step, channel): splitmix64 (Steele, Lea and Flood 2014) of the three
mixed, two 53-bit uniforms, and Box-Muller. Integer array operations only, as a GPU backend
would need.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

__all__ = ["SensorNoise", "counter_normal", "draw_keys", "NOISE_PARTS", "HEADING_CHANNEL", "sensor_channels"]

#: the observation parts that get noise, with their SensorNoise field
NOISE_PARTS: dict[str, str] = {"gravity_in_torso": "gravity", "torso_gyro": "gyro", "joint_pos": "joint_pos",
                               "joint_vel": "joint_vel", "heading_error": "heading"}
#: the counter channel of the heading estimate's noise: past the kernel's channels
#: (:func:`sensor_channels`: 34 for Tulip's 14 joints), so that it is independent of them
HEADING_CHANNEL = 64


def sensor_channels(n_joints: int) -> int:
    """The counter channels the kernel's IMU and encoder noise takes, 0..n-1: gravity (3),
    gyro (3), then the joints' angles and speeds (``n_joints`` each)."""
    return 6 + 2 * n_joints

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1, _M2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)
_STEP_MIX, _CHANNEL_MIX = np.uint64(0xD1B54A32D192ED03), np.uint64(0xAEF17502108EF2D9)


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the observation's sensor noise (see the module doc); 0 = none."""

    gyro: float = 0.0  #: [rad/s] on the IMU's angular velocity
    gravity: float = 0.0  #: [-] on each entry of the gravity direction in the torso frame
    joint_pos: float = 0.0  #: [rad] on the encoders' angles
    joint_vel: float = 0.0  #: [rad/s] on the joint speeds
    heading: float = 0.0  #: [rad] on the IMU's heading (yaw) estimate (TulipWalk-v1's ``heading_error``)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
                raise ValueError(f"sensor_noise {f.name} must be a finite standard deviation >= 0, got {v!r}")
            object.__setattr__(self, f.name, float(v))

    @classmethod
    def coerce(cls, value: SensorNoise | Mapping[str, Any] | None) -> SensorNoise:
        """``value`` as a SensorNoise (None: no noise; a mapping: its fields)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if isinstance(value, Mapping):
            unknown = set(value) - {f.name for f in fields(cls)}
            if unknown:
                raise ValueError(f"sensor_noise has no field {sorted(unknown)}; its fields: "
                                 f"{[f.name for f in fields(cls)]}")
            return cls(**value)
        raise TypeError(f"sensor_noise must be a SensorNoise, a mapping of its fields or None, got {value!r}")

    @property
    def is_off(self) -> bool:
        """Whether every standard deviation is 0 (the exact observation)."""
        return all(getattr(self, f.name) == 0.0 for f in fields(self))


def _splitmix64(x: np.ndarray) -> np.ndarray:
    """splitmix64's output function of ``x + golden`` (uint64 arrays, wrapping arithmetic)."""
    z = x + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def _uniform(bits: np.ndarray) -> np.ndarray:
    """Uniform in (0, 1) from the top 53 bits of uint64 ``bits``."""
    return ((bits >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0 ** -53


def counter_normal(keys: np.ndarray, counter: np.ndarray, n: int, first: int = 0) -> np.ndarray:
    """(B, n) standard normal numbers, a pure function of each row's ``keys`` (B,) uint64,
    ``counter`` (B,) (the step) and the channel first..first+n-1 (see the module doc)."""
    if first < 0 or n < 0:
        raise ValueError(f"channels must be >= 0, got first={first}, n={n}")
    k = np.asarray(keys, dtype=np.uint64)[:, None]
    c = np.asarray(counter).astype(np.uint64)[:, None]
    ch = np.arange(2 * first, 2 * (first + n), dtype=np.uint64)[None, :]
    with np.errstate(over="ignore"):
        bits = _splitmix64(_splitmix64(k ^ (c * _STEP_MIX)) ^ (ch * _CHANNEL_MIX))
    u1, u2 = _uniform(bits[:, 0::2]), _uniform(bits[:, 1::2])
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)


def draw_keys(rngs: Any, ids: np.ndarray) -> np.ndarray:
    """One 63-bit key per env of ``ids`` from its own generator ``rngs[i]`` (the reset's last
    draw), uint64 ``(len(ids),)``."""
    return np.array([rngs[i].integers(0, 2**63, dtype=np.uint64) for i in ids], dtype=np.uint64)

