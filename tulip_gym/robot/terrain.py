"""The ground the robot stands on: flat, a slope, rough ground (a height field) or steps.

A :class:`Terrain` is an experiment setting (like :class:`~tulip_gym.robot.perturb.ModelPerturbation`,
so it has no row in the parameter table): a frozen, validated description of the ground, which

* edits the scene as it is loaded (:meth:`Terrain.build`, on the scene's ``mujoco.MjSpec``):
  ``slope`` tilts the floor plane about y (it passes through the origin, where the robot
  starts); ``rough`` replaces the floor plane by an ``<hfield>`` geom named ``floor`` (i.i.d.
  uniform vertex heights in [-amplitude, amplitude] on a ``cell`` grid, drawn from ``seed``;
  with ``lanes`` = L > 1 the field's width is split into L lanes along x, lane k's heights
  scaled by k / (L - 1): lane 0 flat, the last at the full amplitude, and each episode starts
  in a lane drawn per env (:meth:`Terrain.start_xy`; legged_gym's terrain rows, one field for
  every env of a batch), or, under an env's ``terrain_curriculum``, in the lane its earlier
  episodes earned (:meth:`Terrain.next_level`); ``start_spread`` = s > 0 moves each episode's start sideways by a
  uniform draw in [-s, s] about its lane's centre line, so that the episodes of one field
  walk different ground (the field is the same for every seed);
  ``steps`` lowers the floor plane to the lowest level and adds one box per level above it
  (a staircase of ``step_count`` steps of ``step_height``, each ``step_length`` long, the
  first edge at x = ``step_start``). Every terrain geom copies the floor's contact
  parameters (friction, solref, condim, contype/conaffinity);
* gives the ground's height under any xy (:meth:`Terrain.height`, array operations, the
  bilinear interpolation of the height field's vertices for ``rough``), which the envs use
  to place the robot on the ground at a reset (:meth:`Terrain.clearance`) and to measure the
  torso's height above the ground under it (fall test, observation, rewards).

``flat`` changes nothing: the scene is loaded as it is, the heights are the absolute z.
Signs: ``angle_deg > 0`` rises along +x (uphill for a forward walk), ``step_height > 0``
steps up along +x. The terrain is fixed per env instance (the same ground every episode).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import mujoco
import numpy as np

from tulip_gym.robot.model import TulipModel, geom_reach

__all__ = ["Terrain", "TERRAIN_KINDS", "MAX_SLOPE_DEG", "MAX_ROUGH_AMPLITUDE", "MAX_STEP_HEIGHT"]

#: the terrains an env may stand on
TERRAIN_KINDS = ("flat", "slope", "rough", "steps")
#: the ranges issue 14 asks for: slopes up to +-5 deg, rough ground up to +-1.5 cm, steps up to 2 cm
MAX_SLOPE_DEG = 5.0
MAX_ROUGH_AMPLITUDE = 0.015
MAX_STEP_HEIGHT = 0.02
#: the fields each kind reads (the others keep their defaults; giving one is an error)
_KIND_FIELDS: dict[str, tuple[str, ...]] = {
    "flat": (),
    "slope": ("angle_deg",),
    "rough": ("amplitude", "cell", "seed", "lanes", "start_spread", "x_range", "half_width"),
    "steps": ("step_height", "step_length", "step_count", "step_start", "x_range", "half_width"),
}
#: [m] the least distance of a start from its lane's edge (``start_spread``): the feet
#: (0.12 m from the centre line) and a sideways stagger stay on the lane's ground
START_MARGIN = 0.3
#: the floor geom of the scene (``robot/mjcf.py``'s scene)
FLOOR = "floor"
#: sample points per side of each collision geom's xy footprint for :meth:`Terrain.clearance`
_FOOTPRINT_SAMPLES = 9


@dataclass(frozen=True)
class Terrain:
    """The ground (see the module doc). Build it as ``Terrain("slope", angle_deg=3)`` or from an
    env's keywords ``terrain="slope", terrain_params={"angle_deg": 3}`` (:meth:`coerce`)."""

    kind: str = "flat"
    angle_deg: float = 3.0  #: slope: rise along +x [deg], |angle| <= 5
    amplitude: float = MAX_ROUGH_AMPLITUDE  #: rough: vertex heights in [-amplitude, amplitude] [m], <= 0.015
    cell: float = 0.05  #: rough: grid spacing of the height field [m] (about half a foot length)
    seed: int = 0  #: rough: seed of the vertex heights
    lanes: int = 1  #: rough: lanes across y, amplitude rising from 0 to ``amplitude`` (1: one field)
    #: rough: each episode starts up to this far [m] left or right of its lane's centre line
    #: (drawn per episode; 0: on it), at most the lane's half width less START_MARGIN
    start_spread: float = 0.0
    step_height: float = MAX_STEP_HEIGHT  #: steps: rise of each step [m], 0 < |h| <= 0.02 (< 0: down)
    step_length: float = 0.4  #: steps: run of each step along x [m]
    step_count: int = 5  #: steps: number of steps (the last level runs to the end)
    step_start: float = 0.5  #: steps: x of the first step's edge [m] (the robot starts at x = 0)
    x_range: tuple[float, float] = (-2.0, 18.0)  #: rough/steps: x extent of the generated ground [m]
    half_width: float = 4.0  #: rough/steps: half its extent in y [m]

    def __post_init__(self) -> None:
        if self.kind not in TERRAIN_KINDS:
            raise ValueError(f"Terrain.kind must be one of {TERRAIN_KINDS}, got {self.kind!r}")
        for name in ("angle_deg", "amplitude", "cell", "step_height", "step_length", "step_start", "half_width",
                     "start_spread"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"Terrain.{name} must be a finite number, got {value!r}")
            object.__setattr__(self, name, float(value))
        for name in ("seed", "step_count", "lanes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < (0 if name == "seed" else 1):
                raise ValueError(f"Terrain.{name} must be a whole number >= {0 if name == 'seed' else 1}, got {value!r}")
            object.__setattr__(self, name, int(value))
        try:
            lo, hi = (float(v) for v in self.x_range)
        except (TypeError, ValueError):
            raise ValueError(f"Terrain.x_range must be (x_min, x_max), got {self.x_range!r}") from None
        object.__setattr__(self, "x_range", (lo, hi))
        if not abs(self.angle_deg) <= MAX_SLOPE_DEG:
            raise ValueError(f"Terrain.angle_deg must be within +-{MAX_SLOPE_DEG} deg, got {self.angle_deg}")
        if not 0 < self.amplitude <= MAX_ROUGH_AMPLITUDE:
            raise ValueError(f"Terrain.amplitude must be in (0, {MAX_ROUGH_AMPLITUDE}] m, got {self.amplitude}")
        if not 0 < abs(self.step_height) <= MAX_STEP_HEIGHT:
            raise ValueError(f"Terrain.step_height must be nonzero and within +-{MAX_STEP_HEIGHT} m, "
                             f"got {self.step_height}")
        for name in ("cell", "step_length", "step_start", "half_width"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Terrain.{name} must be > 0, got {getattr(self, name)}")
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < 0 < hi):
            raise ValueError(f"Terrain.x_range must hold the start x = 0 (x_min < 0 < x_max), got {self.x_range}")
        if self.lanes > 1 and 2 * self.half_width / self.lanes < 2 * self.cell:
            raise ValueError(f"Terrain.lanes: {self.lanes} lanes across {2 * self.half_width} m leave less than "
                             f"two cells ({self.cell} m) per lane")
        room = self.half_width / self.lanes - START_MARGIN
        if not 0 <= self.start_spread <= max(room, 0.0):
            raise ValueError(f"Terrain.start_spread must be in [0, {max(room, 0.0):g}] m (a lane's half width "
                             f"{self.half_width / self.lanes:g} m less {START_MARGIN} m), got {self.start_spread}")
        if self.kind == "steps" and not self.step_start + self.step_count * self.step_length < hi:
            raise ValueError(f"Terrain.step_count: {self.step_count} steps of {self.step_length} m from "
                             f"x = {self.step_start} m run past x_range's end {hi} m")

    @classmethod
    def coerce(cls, terrain: Terrain | str | None, params: Mapping[str, Any] | None = None) -> Terrain:
        """A :class:`Terrain` from itself, a kind (``"flat"``, ...) with ``params`` (its fields
        by name, only those the kind reads), or None (flat)."""
        if isinstance(terrain, cls):
            if params:
                raise ValueError("terrain_params go with terrain given as a kind name, not with a Terrain")
            return terrain
        kind = "flat" if terrain is None else terrain
        if not isinstance(kind, str):
            raise TypeError(f"terrain must be a Terrain, one of {TERRAIN_KINDS} or None, got {type(terrain).__name__}")
        if kind not in TERRAIN_KINDS:
            raise ValueError(f"terrain must be one of {TERRAIN_KINDS}, got {kind!r}")
        params = dict(params or {})
        known = {f.name for f in fields(cls)} - {"kind"}
        unknown = sorted(set(params) - known)
        if unknown:
            raise ValueError(f"unknown terrain_params {unknown}; the fields are {sorted(known)}")
        foreign = sorted(set(params) - set(_KIND_FIELDS[kind]))
        if foreign:
            raise ValueError(f"terrain_params {foreign} do not apply to terrain {kind!r}, which reads "
                             f"{list(_KIND_FIELDS[kind])}")
        return cls(kind, **params)

    @property
    def is_flat(self) -> bool:
        return self.kind == "flat"

    # ------------------------------------------------------------------ geometry
    def _steps_edges(self) -> np.ndarray:
        return self.step_start + self.step_length * np.arange(self.step_count)

    def _grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """rough: the vertices' x (ncol,), y (nrow,) and heights (nrow, ncol) [m], from ``seed``;
        the heights rescaled so that their min and max are exactly -amplitude and +amplitude
        (lane k's, k / (lanes - 1) of them)."""
        lo, hi = self.x_range
        ncol = int(round((hi - lo) / self.cell)) + 1
        nrow = int(round(2 * self.half_width / self.cell)) + 1
        raw = np.random.default_rng(self.seed).uniform(-1.0, 1.0, (nrow, ncol))
        gy = np.linspace(-self.half_width, self.half_width, nrow)
        scale = self._lane_scale(gy)
        for k in np.unique(scale):  # each lane to [0, 1], both ends reached (MuJoCo rescales a
            rows = scale == k  # field whose data do not span [0, 1]: the last lane must)
            part = raw[rows]
            raw[rows] = (part - part.min()) / (part.max() - part.min())
        return np.linspace(lo, hi, ncol), gy, self.amplitude * (2 * raw - 1) * scale[:, None]

    def _lane_scale(self, y: np.ndarray) -> np.ndarray:
        """rough: the amplitude's fraction at ``y``: k / (lanes - 1) in lane k (1 with one lane)."""
        if self.lanes == 1:
            return np.ones(np.shape(y))
        width = 2 * self.half_width / self.lanes
        lane = np.clip(np.floor((y + self.half_width) / width), 0, self.lanes - 1)
        return lane / (self.lanes - 1)

    @property
    def lane_centers(self) -> np.ndarray:
        """(lanes,) the y [m] of each lane's centre line (0 with one lane)."""
        width = 2 * self.half_width / self.lanes
        return -self.half_width + width * (np.arange(self.lanes) + 0.5) if self.lanes > 1 else np.zeros(1)

    @property
    def start_draws(self) -> int:
        """How many uniform draws :meth:`start_xy` takes per episode: one for the lane (with
        several), one for the sideways spread (with one); 0: every episode starts at the origin."""
        return int(self.lanes > 1) + int(self.start_spread > 0)

    def start_xy(self, u: np.ndarray, lane: np.ndarray | None = None) -> np.ndarray | None:
        """The episodes' start positions (n, 2) [m] from uniform draws ``u`` (n, start_draws)
        in [0, 1): x = 0, y on the centre line of lane floor(u[:, 0] lanes) (with several),
        plus (2 u[:, -1] - 1) start_spread (with a spread); None when nothing is drawn
        (everything starts at the origin). ``lane`` (n,) whole numbers in [0, lanes): these
        lanes instead of the drawn ones (a terrain curriculum; the draw is made all the same,
        so the generator's stream does not depend on it)."""
        if not self.start_draws:
            return None
        u = np.asarray(u, dtype=float).reshape(-1, self.start_draws)
        y = np.zeros(u.shape[0])
        if self.lanes > 1:
            drawn = np.minimum((u[:, 0] * self.lanes).astype(int), self.lanes - 1)
            if lane is not None:
                lane = np.asarray(lane)
                if lane.shape != drawn.shape or not np.all((lane >= 0) & (lane < self.lanes) & (lane == np.round(lane))):
                    raise ValueError(f"start lanes must be {drawn.shape[0]} whole numbers in [0, {self.lanes}), "
                                     f"got {lane!r}")
            y = self.lane_centers[drawn if lane is None else lane.astype(int)]
        if self.start_spread > 0:
            y = y + (2 * u[:, -1] - 1) * self.start_spread
        return np.stack([np.zeros(y.shape), y], axis=-1)

    def next_level(self, level: np.ndarray, fell: np.ndarray, survived: np.ndarray) -> np.ndarray:
        """A terrain curriculum's next lanes (legged_gym's terrain levels, with the lanes as the
        levels): an episode that ran to its time limit (``survived``) moves its env one lane
        up, to rougher ground (at most the last), one that ended in a fall (``fell``) one lane
        down (at least the flat first); any other keeps its lane. Arrays of one shape, (n,)."""
        level = np.asarray(level, dtype=np.int64)
        return np.where(fell, np.maximum(level - 1, 0),
                        np.where(survived, np.minimum(level + 1, self.lanes - 1), level))

    def height(self, xy: np.ndarray) -> np.ndarray:
        """The ground's height [m] under the points ``xy`` (..., 2): 0 (flat), x tan(angle)
        (slope), the level of the step the point is on (steps) or the height field's vertices
        interpolated bilinearly (rough; clamped to its edge outside it)."""
        x, y = xy[..., 0], xy[..., 1]
        if self.kind == "flat":
            return np.zeros(x.shape)
        if self.kind == "slope":
            return x * math.tan(math.radians(self.angle_deg))
        if self.kind == "steps":
            return self.step_height * (x[..., None] >= self._steps_edges()).sum(-1)
        gx, gy, h = self._height_grid
        fx = np.clip((x - gx[0]) / (gx[1] - gx[0]), 0, gx.size - 1)
        fy = np.clip((y - gy[0]) / (gy[1] - gy[0]), 0, gy.size - 1)
        c0 = np.minimum(np.floor(fx).astype(int), gx.size - 2)
        r0 = np.minimum(np.floor(fy).astype(int), gy.size - 2)
        tx, ty = fx - c0, fy - r0
        return ((1 - ty) * ((1 - tx) * h[r0, c0] + tx * h[r0, c0 + 1])
                + ty * ((1 - tx) * h[r0 + 1, c0] + tx * h[r0 + 1, c0 + 1]))

    @property
    def _height_grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cached = self.__dict__.get("_grid_cache")
        if cached is None:
            cached = self._grid()
            object.__setattr__(self, "_grid_cache", cached)
        return cached

    def clearance(self, robot: TulipModel, geom_xpos: np.ndarray, geom_xmat: np.ndarray) -> np.ndarray:
        """(B,) how far the robot's collision geoms are above the ground at a batch of poses
        (``geom_xpos`` (B, ngeom, 3), ``geom_xmat`` (B, ngeom, 9)): the min over its geoms of
        height above the ground: boxes (the soles) sampled on a 9 x 9 x 9 lattice of their
        solid, corners included (exact for flat and slope, for steps and rough within the
        lattice's spacing); spheres and ellipsoids by their lowest z minus the highest ground
        under their xy bounding square (9 x 9 samples; conservative: never below the ground). Subtracting it from the
        root's z puts the robot on the ground; flat: ``robot.lowest_points``, bit for bit."""
        if self.is_flat:
            return robot.lowest_points(geom_xpos, geom_xmat)
        gap = np.full(geom_xpos.shape[0], np.inf)
        grid = np.linspace(-1.0, 1.0, _FOOTPRINT_SAMPLES)
        square = np.stack(np.meshgrid(grid, grid, indexing="ij"), -1).reshape(-1, 2)  # (S, 2)
        cube = np.stack(np.meshgrid(grid, grid, grid, indexing="ij"), -1).reshape(-1, 3)  # (S3, 3)
        for kind, ids, size in robot.collision_groups:
            pos = np.take(geom_xpos, ids, axis=1)  # (B, k, 3)
            rot = np.take(geom_xmat, ids, axis=1).reshape(pos.shape[:2] + (3, 3))
            if kind == mujoco.mjtGeom.mjGEOM_BOX:  # points of the solid box, corners included
                points = pos[:, :, None, :] + np.einsum("bkij,ksj->bksi", rot, cube * size[:, None, :])
                gap = np.minimum(gap, (points[..., 2] - self.height(points[..., :2])).min(-1).min(-1))
                continue
            half = np.stack([geom_reach(kind, rot[..., axis, :], size) for axis in (0, 1)], -1)  # (B, k, 2)
            points = pos[:, :, None, :2] + square * half[:, :, None, :]  # (B, k, S, 2)
            bottom = pos[..., 2] - geom_reach(kind, rot[..., 2, :], size)
            gap = np.minimum(gap, (bottom - self.height(points).max(-1)).min(-1))
        return gap

    # ------------------------------------------------------------------ the scene
    def build(self, spec: mujoco.MjSpec) -> None:
        """Edit the scene's spec in place (see the module doc); flat leaves it untouched."""
        if self.is_flat:
            return
        floor = spec.geom(FLOOR)
        if floor is None:
            raise ValueError(f"terrain {self.kind!r}: the scene has no geom named {FLOOR!r}")
        if self.kind == "slope":
            half = math.radians(self.angle_deg) / 2  # rotate about -y: the normal leans to -x
            floor.quat = [math.cos(half), 0.0, -math.sin(half), 0.0]
        elif self.kind == "rough":
            gx, gy, h = self._height_grid
            lo, hi = self.x_range
            spec.add_hfield(name="terrain", nrow=gy.size, ncol=gx.size,
                            size=[(hi - lo) / 2, self.half_width, 2 * self.amplitude, self.amplitude],
                            userdata=((h + self.amplitude) / (2 * self.amplitude)).ravel().tolist())
            floor.type = mujoco.mjtGeom.mjGEOM_HFIELD
            floor.hfieldname = "terrain"
            floor.pos = [(hi + lo) / 2, 0.0, -self.amplitude]
        else:
            self._build_steps(spec, floor)

    def _build_steps(self, spec: mujoco.MjSpec, floor: Any) -> None:
        """The floor plane at the lowest level, a box per higher level (from it up to the level)."""
        lo, hi = self.x_range
        edges = np.concatenate([[lo], self._steps_edges(), [hi]])
        levels = self.step_height * np.arange(self.step_count + 1)
        base = float(levels.min())
        floor.pos = [0.0, 0.0, base]
        world = spec.worldbody
        for i, level in enumerate(levels):
            if level <= base:
                continue
            depth = (level - base) / 2
            world.add_geom(name=f"step_{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                           pos=[(edges[i] + edges[i + 1]) / 2, 0.0, base + depth],
                           size=[(edges[i + 1] - edges[i]) / 2, self.half_width, depth],
                           contype=floor.contype, conaffinity=floor.conaffinity, condim=floor.condim,
                           friction=floor.friction, solref=floor.solref, material=floor.material)

    def load(self, path: str) -> mujoco.MjModel:
        """Compile the scene file ``path`` on this terrain."""
        spec = mujoco.MjSpec.from_file(str(path))
        self.build(spec)
        return spec.compile()

