"""The client's own types: models, map options, actors and answers.

Units are in the names, as in the proto: meters (`_m`), seconds (`_s`),
radians (`_rad`), meters per second (`_mps`). Headings are radians
counter-clockwise from +x. A place nobody reaches is NaN in a float
array, never 0.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal, Union

import numpy as np
import numpy.typing as npt

from .v1 import common_pb2, costmaps_pb2

Algorithm = Literal["exact", "monte-carlo", "grassfire"]


@dataclass(frozen=True)
class Model:
    """Which model answers: an agent class, one of its variants (None for
    the class's own graph) and a behavior.

    `Model.parse("soldier:run")` and `Model.parse("soldier/wounded:walk")`
    read the strings every call also accepts in place of a Model.
    """

    class_name: str
    behavior: str
    variant: str | None = None

    def __post_init__(self) -> None:
        for name in ("class_name", "behavior"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value:
                raise ValueError(f"Model.{name} must be a non-empty string, not {value!r}")
        if self.variant is not None and not isinstance(self.variant, str):
            raise ValueError(f"Model.variant must be a string or None, not {self.variant!r}")

    @classmethod
    def parse(cls, text: str) -> Model:
        """`CLASS:BEHAVIOR` or `CLASS/VARIANT:BEHAVIOR`."""
        head, sep, behavior = text.rpartition(":")
        if not sep or not head or not behavior:
            raise ValueError(f"model {text!r}: expected CLASS:BEHAVIOR or CLASS/VARIANT:BEHAVIOR")
        class_name, slash, variant = head.partition("/")
        if slash and not variant:
            raise ValueError(f"model {text!r}: the variant after '/' is empty")
        return cls(class_name, behavior, variant or None)

    def __str__(self) -> str:
        head = f"{self.class_name}/{self.variant}" if self.variant else self.class_name
        return f"{head}:{self.behavior}"

    def to_pb(self) -> common_pb2.ModelRef:
        return common_pb2.ModelRef(
            class_name=self.class_name, variant=self.variant or "", behavior=self.behavior
        )


ModelLike = Union[Model, str]


def as_model(model: ModelLike, what: str = "model") -> Model:
    if isinstance(model, Model):
        return model
    if isinstance(model, str):
        return Model.parse(model)
    raise TypeError(f"{what}: expected a motioncost.Model or 'CLASS[/VARIANT]:BEHAVIOR', not {model!r}")


@dataclass(frozen=True)
class MapOptions:
    """How the server computes a map: the flags of `motioncost costmap` and
    `motioncost client …`, with their defaults (`--size-m` is `size_m`).

    Every call that takes `options=` also takes these as keywords; both
    together means the keywords change the options given.
    """

    #: Side of the square map, meters (the paper's 50 ft).
    size_m: float = 15.24
    #: Cells per side.
    cells: int = 10
    #: exact (best-first, deterministic), monte-carlo (the paper's random
    #: walks) or grassfire (the constant-speed baseline).
    algorithm: Algorithm = "exact"
    #: Monte Carlo: most walks (None: the server's limit).
    iterations: int | None = None
    #: Monte Carlo: stop after this many walks in a row improve nothing.
    patience: int = 100_000
    #: Monte Carlo: stop after this many seconds.
    time_limit_s: float = 60.0
    #: Monte Carlo seed.
    seed: int = 0
    #: Exact: heading bins per turn.
    heading_bins: int = 32
    #: Exact: search lattice cells per map cell side.
    subdivision: int = 1
    #: Exact: smallest search lattice cell, meters (0: as fine as the map).
    lattice_m: float = 0.5
    #: Longest walk or search path, frames (None: from size and top speed).
    max_depth_frames: int | None = None
    #: Cost weight of the squared root-to-cell-centre distance, frames/m².
    alpha: float = 0.0
    #: The agent's current ground speed, m/s: start only from frames
    #: within speed_tol of it (None: from any state).
    speed: float | None = None
    speed_tol: float = 0.3
    #: The agent's current turn rate, rad/s, left positive (with speed).
    turn_rate: float | None = None
    turn_tol: float = 0.35
    #: What is left of the agent's reserve, 0 (spent) to 1 (fresh), for a
    #: class that tires (with speed: the server reads it from the motion).
    reserve: float = 1.0

    def __post_init__(self) -> None:
        # Zero means "the server's default" on the wire, so these two are
        # checked here, as the CLI does, instead of meaning something else.
        if not (isinstance(self.size_m, (int, float)) and math.isfinite(self.size_m) and self.size_m > 0):
            raise ValueError(f"size_m {self.size_m!r}: must be a positive number of meters")
        if not (isinstance(self.cells, (int, np.integer)) and not isinstance(self.cells, bool) and self.cells >= 1):
            raise ValueError(f"cells {self.cells!r}: must be a whole number from 1")
        if self.cells >= 2**32:
            raise ValueError(f"cells {self.cells}: too many")
        algorithm = str(self.algorithm).replace("_", "-")
        if algorithm not in ("exact", "monte-carlo", "grassfire"):
            raise ValueError(f"algorithm {self.algorithm!r}: expected exact, monte-carlo or grassfire")
        object.__setattr__(self, "algorithm", algorithm)
        if self.turn_rate is not None and self.speed is None:
            raise ValueError("turn_rate needs speed (the agent's current motion)")

    def to_pb(self, world: common_pb2.WorldRef | None = None) -> common_pb2.MapOptions:
        m = common_pb2.MapOptions(
            grid=common_pb2.Grid(size_m=float(self.size_m), cells=int(self.cells)),
            alpha=float(self.alpha),
        )
        if self.algorithm == "exact":
            m.exact.CopyFrom(
                common_pb2.Exact(
                    heading_bins=self.heading_bins,
                    subdivision=self.subdivision,
                    min_lattice_m=float(self.lattice_m),
                )
            )
        elif self.algorithm == "monte-carlo":
            mc = common_pb2.MonteCarlo(
                seed=self.seed, patience=self.patience, time_limit_s=float(self.time_limit_s)
            )
            if self.iterations is not None:
                mc.max_walks = self.iterations
            m.monte_carlo.CopyFrom(mc)
        else:
            m.grassfire.SetInParent()
        if self.max_depth_frames is not None:
            m.max_depth_frames = self.max_depth_frames
        if self.speed is not None:
            m.current.CopyFrom(motion_pb(self.speed, self.speed_tol, self.turn_rate, self.turn_tol, self.reserve))
        elif self.reserve != 1.0:
            raise ValueError(f"reserve {self.reserve!r} needs speed: the server reads it from the current motion")
        if world is not None:
            m.world.CopyFrom(world)
        return m


def motion_pb(
    speed: float, speed_tol: float, turn_rate: float | None, turn_tol: float, reserve: float = 1.0
) -> common_pb2.MotionState:
    state = common_pb2.MotionState(
        speed_mps=float(speed),
        speed_tolerance_mps=float(speed_tol),
        turn_tolerance_rad_s=float(turn_tol),
        reserve_fraction=float(reserve),
    )
    if turn_rate is not None:
        state.turn_rate_rad_s = float(turn_rate)
    return state


def map_options(options: MapOptions | None, keywords: dict) -> MapOptions:
    """`options` changed by `keywords` (CLI names), or the defaults so
    changed; an unknown keyword is a TypeError naming it."""
    known = {f.name for f in dataclasses.fields(MapOptions)}
    unknown = sorted(set(keywords) - known)
    if unknown:
        raise TypeError(f"unknown map option {', '.join(unknown)}; map options are {', '.join(sorted(known))}")
    if options is None:
        return MapOptions(**keywords)
    if not isinstance(options, MapOptions):
        raise TypeError(f"options: expected a motioncost.MapOptions, not {type(options).__name__}")
    return dataclasses.replace(options, **keywords) if keywords else options


WorldLike = Union[str, tuple[str, int], None]


def world_ref(world: WorldLike) -> common_pb2.WorldRef | None:
    """A stored world: `"NAME"` (its current version), `"NAME@VERSION"` or
    `(NAME, VERSION)`."""
    if world is None:
        return None
    if isinstance(world, tuple):
        name, version = world
    elif isinstance(world, str):
        name, sep, v = world.partition("@")
        version = None
        if sep:
            if not v.isdigit() or int(v) < 1:
                raise ValueError(f"world {world!r}: expected NAME[@VERSION], the version a whole number from 1")
            version = int(v)
    else:
        raise TypeError(f"world: expected 'NAME[@VERSION]' or (NAME, VERSION), not {world!r}")
    if not name:
        raise ValueError(f"world {world!r}: the world needs a name")
    ref = common_pb2.WorldRef(name=name)
    if version is not None:
        ref.version = int(version)
    return ref


@dataclass(frozen=True)
class Actor:
    """An agent or opponent on the field: its model, its pose
    (x_m, y_m, heading_rad) and, optionally, how it moves now (speed in
    m/s, turn rate in rad/s) so that its map starts from frames moving so,
    and how much of its reserve is left (for a class that tires).

    Calls also take a `(model, pose)` tuple.
    """

    model: ModelLike
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    speed: float | None = None
    speed_tol: float = 0.3
    turn_rate: float | None = None
    turn_tol: float = 0.35
    #: What is left of its reserve, 0 (spent) to 1 (fresh) (with speed).
    reserve: float = 1.0

    def to_pb(self, what: str):
        from .v1 import queries_pb2

        actor = queries_pb2.Actor(model=as_model(self.model, f"{what}.model").to_pb(), pose=pose_pb(self.pose, f"{what}.pose"))
        if self.speed is not None:
            actor.current.CopyFrom(motion_pb(self.speed, self.speed_tol, self.turn_rate, self.turn_tol, self.reserve))
        elif self.turn_rate is not None:
            raise ValueError(f"{what}: turn_rate needs speed")
        elif self.reserve != 1.0:
            raise ValueError(f"{what}: reserve needs speed")
        return actor


ActorLike = Union[Actor, tuple]


def as_actor(actor: ActorLike, what: str) -> Actor:
    if isinstance(actor, Actor):
        return actor
    if isinstance(actor, tuple) and len(actor) == 2:
        return Actor(actor[0], tuple(actor[1]))
    raise TypeError(f"{what}: expected a motioncost.Actor or (model, (x_m, y_m, heading_rad)), not {actor!r}")


def pose_pb(pose, what: str) -> common_pb2.Pose:
    values = np.asarray(pose, dtype=np.float64)
    if values.shape != (3,):
        raise ValueError(f"{what}: expected (x_m, y_m, heading_rad), got shape {values.shape}")
    if not np.isfinite(values).all():
        raise ValueError(f"{what}: {tuple(values)} is not finite")
    return common_pb2.Pose(x_m=values[0], y_m=values[1], heading_rad=values[2])


def point_pb(point, what: str) -> common_pb2.Point:
    values = np.asarray(point, dtype=np.float64)
    if values.shape != (2,):
        raise ValueError(f"{what}: expected (x_m, y_m), got shape {values.shape}")
    if not np.isfinite(values).all():
        raise ValueError(f"{what}: {tuple(values)} is not finite")
    return common_pb2.Point(x_m=values[0], y_m=values[1])


@dataclass
class CostMap:
    """Seconds to reach every cell around the agent, in its local frame
    (+x ahead, +y to its left): `seconds[row, col]`, rows by increasing y,
    NaN where unreachable. The agent stands in cell `origin` (col, row);
    cell (col, row)'s centre is `((col - origin[0]) * cell_size_m,
    (row - origin[1]) * cell_size_m)` in that frame."""

    seconds: npt.NDArray[np.float64]
    origin: tuple[int, int]
    cell_size_m: float
    #: The map's figures (algorithm, cells reached, compute seconds, …).
    stats: costmaps_pb2.MapStats
    cache_key: str
    cached: bool
    #: The world pose a map with obstacles holds at (x_m, y_m,
    #: heading_rad); None for an open map.
    anchor: tuple[float, float, float] | None = None
    png: bytes = b""

    def local_xy(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Each cell centre's local x and y, meters, shaped like `seconds`."""
        rows, cols = self.seconds.shape
        x = (np.arange(cols) - self.origin[0]) * self.cell_size_m
        y = (np.arange(rows) - self.origin[1]) * self.cell_size_m
        return np.meshgrid(x, y)


@dataclass(frozen=True)
class ReachCell:
    col: int
    row: int
    #: Cell centre in world meters.
    x_m: float
    y_m: float
    self_s: float
    #: The fastest opponent's seconds; NaN when no opponent reaches it.
    opponent_s: float
    #: opponent_s - (self_s + action_time_s); NaN when no opponent arrives.
    margin_s: float
    score: float
    p_first: float


@dataclass
class Reach:
    """Where the agent gets first: the best cell (None when no cell
    qualifies) and every listed cell as arrays, best first."""

    best: ReachCell | None
    col: npt.NDArray[np.int64]
    row: npt.NDArray[np.int64]
    x_m: npt.NDArray[np.float64]
    y_m: npt.NDArray[np.float64]
    self_s: npt.NDArray[np.float64]
    opponent_s: npt.NDArray[np.float64]
    margin_s: npt.NDArray[np.float64]
    score: npt.NDArray[np.float64]
    p_first: npt.NDArray[np.float64]
    png: bytes = b""

    def __len__(self) -> int:
        return len(self.p_first)


@dataclass
class Selection:
    """The cheapest reachable behavior (None when none reaches the goal)
    and each behavior's seconds, NaN where it cannot reach it."""

    best: str | None
    seconds: dict[str, float] = field(default_factory=dict)
