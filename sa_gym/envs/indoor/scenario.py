"""Indoor scenarios as data: walls, doorways, objects, a docking table and gaps.

A :class:`Scenario` is plain, frozen data. It is loaded from JSON (``assets/indoor/
scenarios/*.json``) with validation that names the bad field and value, or drawn by
:func:`random_scenario`. :mod:`sa_gym.envs.indoor.model` turns it into a MuJoCo model;
:mod:`sa_gym.envs.indoor.semantics` extracts its semantic components.

JSON schema (lengths in metres, angles in radians, map frame; every coordinate and size
within +-``MAX_COORDINATE`` = 1000 m)::

    {
      "name": "office",
      "bounds": [xmin, ymin, xmax, ymax],
      "walls":    [{"id": "w_south", "start": [x, y], "end": [x, y], "thickness": 0.15}],
      "doorways": [{"id": "door_a", "wall": "w_mid", "offset": 2.5, "width": 1.0}],
      "objects":  [{"id": "crate", "shape": "box", "pos": [x, y], "yaw": 0.3,
                    "size": [hx, hy], "height": 0.8},
                   {"id": "bin", "shape": "cylinder", "pos": [x, y], "radius": 0.3}],
      "docking_tables": [{"id": "table", "pos": [x, y], "yaw": 0.0,
                          "size": [hx, hy], "height": 0.55}],
      "gaps": [{"id": "gap_a", "objects": ["pillar_1", "pillar_2"]}]
    }

A doorway is an opening of ``width`` metres centred ``offset`` metres from the start of its
wall; the wall is cut into the pieces on either side. A gap is the narrow passage between two
objects; its centre is midway between their facing surfaces. The robot docks *under* the table:
the table top is above the robot and only its four legs collide.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from sa_gym.envs._params import flag, integer, real, reals
from sa_gym.envs.indoor.geometry import Box2D, Disc2D, Shape2D, clearance
from sa_gym._io import atomic_write
from sa_gym.paths import asset_path, assets_dir

#: Robot footprint radius used for clearance checks (matches ``assets/indoor/robot.xml``).
ROBOT_RADIUS = 0.25
#: Height of the robot's top (the docking table must be higher).
ROBOT_HEIGHT = 0.35
#: Table legs: radius and inset from the table top's corners.
TABLE_LEG_RADIUS = 0.03
TABLE_LEG_INSET = 0.04
#: every coordinate and size of a scenario lies within +-this many metres (an indoor map)
MAX_COORDINATE = 1000.0


@dataclass(frozen=True)
class Wall:
    """A straight wall segment from ``start`` to ``end`` with a thickness."""

    id: str
    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float = 0.15
    height: float = 1.0

    @property
    def length(self) -> float:
        return math.dist(self.start, self.end)

    @property
    def direction(self) -> np.ndarray:
        d = np.subtract(self.end, self.start)
        return d / np.linalg.norm(d)

    def box(self) -> Box2D:
        c = tuple((np.add(self.start, self.end) / 2.0).tolist())
        d = self.direction
        return Box2D(c, math.atan2(d[1], d[0]), (self.length / 2.0, self.thickness / 2.0))


@dataclass(frozen=True)
class Doorway:
    """An opening of ``width`` in wall ``wall``, centred ``offset`` from the wall's start."""

    id: str
    wall: str
    offset: float
    width: float = 1.0


@dataclass(frozen=True)
class SceneObject:
    """A box (half extents ``size``) or a cylinder (``radius``) at any planar pose."""

    id: str
    shape: str
    pos: tuple[float, float]
    yaw: float = 0.0
    size: tuple[float, float] = (0.3, 0.3)
    radius: float = 0.3
    height: float = 0.8

    def shape2d(self) -> Shape2D:
        if self.shape == "box":
            return Box2D(self.pos, self.yaw, self.size)
        return Disc2D(self.pos, self.radius)


@dataclass(frozen=True)
class DockingTable:
    """A table the robot docks under: top of half extents ``size`` at ``height``."""

    id: str
    pos: tuple[float, float]
    yaw: float = 0.0
    size: tuple[float, float] = (0.6, 0.45)
    height: float = 0.55

    def leg_centers(self) -> np.ndarray:
        """Map-frame centres of the four legs, shape (4, 2)."""
        hx = self.size[0] - TABLE_LEG_INSET - TABLE_LEG_RADIUS
        hy = self.size[1] - TABLE_LEG_INSET - TABLE_LEG_RADIUS
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.asarray(self.pos) + local @ np.array([[c, s], [-s, c]])

    def leg_discs(self) -> list[Disc2D]:
        return [Disc2D(tuple(p), TABLE_LEG_RADIUS) for p in self.leg_centers().tolist()]


@dataclass(frozen=True)
class Gap:
    """The narrow passage between two objects (ids in ``objects``)."""

    id: str
    objects: tuple[str, str]


@dataclass(frozen=True)
class Scenario:
    """A complete indoor scenario. Build one with :func:`load_scenario` or directly."""

    name: str
    bounds: tuple[float, float, float, float]
    walls: tuple[Wall, ...] = ()
    doorways: tuple[Doorway, ...] = ()
    objects: tuple[SceneObject, ...] = ()
    docking_tables: tuple[DockingTable, ...] = ()
    gaps: tuple[Gap, ...] = ()
    description: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        validate_scenario(self)

    # -- derived geometry ---------------------------------------------------------------
    def object(self, object_id: str) -> SceneObject:
        for o in self.objects:
            if o.id == object_id:
                return o
        raise KeyError(object_id)

    def wall_pieces(self) -> list[Wall]:
        """Walls after cutting the doorway openings (pieces named ``<wall>/<k>``)."""
        pieces: list[Wall] = []
        for w in self.walls:
            cuts = sorted(
                (d.offset - d.width / 2.0, d.offset + d.width / 2.0)
                for d in self.doorways
                if d.wall == w.id
            )
            if not cuts:
                pieces.append(w)
                continue
            d = w.direction
            s = 0.0
            k = 0
            for lo, hi in [*cuts, (w.length, w.length)]:
                if lo - s > 1e-6:
                    a = tuple((np.asarray(w.start) + s * d).tolist())
                    b = tuple((np.asarray(w.start) + lo * d).tolist())
                    pieces.append(Wall(f"{w.id}/{k}", a, b, w.thickness, w.height))
                    k += 1
                s = hi
        return pieces

    def obstacles(self) -> list[Shape2D]:
        """Every 2D footprint the robot can collide with."""
        shapes: list[Shape2D] = [w.box() for w in self.wall_pieces()]
        shapes += [o.shape2d() for o in self.objects]
        for t in self.docking_tables:
            shapes += t.leg_discs()
        return shapes

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("description")
        if self.description:
            d["description"] = self.description
        return d


# -- validation --------------------------------------------------------------------------


def _fail(where: str, field_name: str, value, fix: str) -> None:
    raise ValueError(f"scenario {where}: invalid {field_name}={value!r}; {fix}")


def _check_point(where: str, name: str, p) -> None:
    try:
        reals(name, p, 2, low=-MAX_COORDINATE, high=MAX_COORDINATE)
    except (TypeError, ValueError):
        _fail(where, name, p, f"expected two finite numbers [x, y] within +-{MAX_COORDINATE:g} m")


def _num(where: str, name: str, value, **bounds) -> None:
    """A numeric field: a finite real number (not a bool or a string) within ``bounds``."""
    try:
        real(name, value, **bounds)
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"scenario {where}: invalid {exc}") from None


def validate_scenario(sc: Scenario) -> None:
    """Raise ``ValueError`` naming the field and value of the first inconsistency (``TypeError``
    for a value of the wrong kind, such as a string where a number belongs)."""
    where = repr(sc.name)
    try:
        xmin, ymin, xmax, ymax = reals("bounds", sc.bounds, 4, low=-MAX_COORDINATE, high=MAX_COORDINATE)
    except (TypeError, ValueError):
        _fail(where, "bounds", sc.bounds,
              f"expected four finite numbers [xmin, ymin, xmax, ymax] within +-{MAX_COORDINATE:g} m")
    if not (xmax > xmin and ymax > ymin):
        _fail(where, "bounds", sc.bounds, "expected [xmin, ymin, xmax, ymax] with max > min")
    ids: set[str] = set()
    for kind, items in (
        ("walls", sc.walls),
        ("doorways", sc.doorways),
        ("objects", sc.objects),
        ("docking_tables", sc.docking_tables),
        ("gaps", sc.gaps),
    ):
        for i, it in enumerate(items):
            if not isinstance(it.id, str) or not it.id or "/" in it.id:
                _fail(where, f"{kind}[{i}].id", it.id, "ids are non-empty strings without '/'")
            if it.id in ids:
                _fail(where, f"{kind}[{i}].id", it.id, "ids must be unique in a scenario")
            ids.add(it.id)
    walls = {w.id: w for w in sc.walls}
    for i, w in enumerate(sc.walls):
        _check_point(where, f"walls[{i}].start", w.start)
        _check_point(where, f"walls[{i}].end", w.end)
        _num(where, f"walls[{i}].thickness", w.thickness)
        _num(where, f"walls[{i}].height", w.height)
        if w.length < 0.05:
            _fail(where, f"walls[{i}].end", w.end, "a wall must be at least 0.05 m long")
        if not 0.01 <= w.thickness <= 1.0:
            _fail(where, f"walls[{i}].thickness", w.thickness, "use 0.01..1.0 m")
        if not 0.4 <= w.height <= 5.0:
            _fail(where, f"walls[{i}].height", w.height, "use 0.4..5.0 m (the laser is at 0.2 m)")
    for i, d in enumerate(sc.doorways):
        if d.wall not in walls:
            _fail(where, f"doorways[{i}].wall", d.wall, f"name one of the walls {sorted(walls)}")
        w = walls[d.wall]
        _num(where, f"doorways[{i}].width", d.width)
        _num(where, f"doorways[{i}].offset", d.offset)
        if not 2 * ROBOT_RADIUS + 0.1 <= d.width <= 4.0:
            _fail(where, f"doorways[{i}].width", d.width,
                  f"use {2 * ROBOT_RADIUS + 0.1:.2f}..4.0 m so the robot fits through")
        if not (d.width / 2.0 <= d.offset <= w.length - d.width / 2.0):
            _fail(where, f"doorways[{i}].offset", d.offset,
                  f"the opening must lie within wall {w.id!r} of length {w.length:.2f} m")
    for i, o in enumerate(sc.objects):
        _check_point(where, f"objects[{i}].pos", o.pos)
        _num(where, f"objects[{i}].yaw", o.yaw, fix="radians")
        _num(where, f"objects[{i}].height", o.height)
        if o.shape == "box":
            _check_point(where, f"objects[{i}].size", o.size)
        if o.shape == "cylinder":
            _num(where, f"objects[{i}].radius", o.radius, high=MAX_COORDINATE)
        if not isinstance(o.shape, str) or o.shape not in ("box", "cylinder"):
            _fail(where, f"objects[{i}].shape", o.shape, "use 'box' or 'cylinder'")
        if o.shape == "box" and (len(o.size) != 2 or min(o.size) <= 0.02):
            _fail(where, f"objects[{i}].size", o.size, "half extents [hx, hy] > 0.02 m")
        if o.shape == "cylinder" and not o.radius > 0.02:
            _fail(where, f"objects[{i}].radius", o.radius, "use a radius > 0.02 m")
        if not 0.3 <= o.height <= 3.0:
            _fail(where, f"objects[{i}].height", o.height, "use 0.3..3.0 m (the laser is at 0.2 m)")
        if not (xmin <= o.pos[0] <= xmax and ymin <= o.pos[1] <= ymax):
            _fail(where, f"objects[{i}].pos", o.pos, f"must lie inside bounds {sc.bounds}")
    for i, t in enumerate(sc.docking_tables):
        _check_point(where, f"docking_tables[{i}].pos", t.pos)
        _check_point(where, f"docking_tables[{i}].size", t.size)
        _num(where, f"docking_tables[{i}].yaw", t.yaw, fix="radians")
        _num(where, f"docking_tables[{i}].height", t.height)
        if not (xmin <= t.pos[0] <= xmax and ymin <= t.pos[1] <= ymax):
            _fail(where, f"docking_tables[{i}].pos", t.pos, f"must lie inside bounds {sc.bounds}")
        inner = min(t.size) - TABLE_LEG_INSET - 2 * TABLE_LEG_RADIUS
        if inner < ROBOT_RADIUS + 0.03:
            _fail(where, f"docking_tables[{i}].size", t.size,
                  f"half extents must leave room for the robot between the legs "
                  f"(>= {ROBOT_RADIUS + 0.03 + TABLE_LEG_INSET + 2 * TABLE_LEG_RADIUS:.2f} m)")
        if t.height < ROBOT_HEIGHT + 0.05:
            _fail(where, f"docking_tables[{i}].height", t.height,
                  f"the robot ({ROBOT_HEIGHT} m high) must fit under: use >= {ROBOT_HEIGHT + 0.05} m")
    objs = {o.id: o for o in sc.objects}
    for i, g in enumerate(sc.gaps):
        if (not isinstance(g.objects, (tuple, list)) or len(g.objects) != 2
                or any(o not in objs for o in g.objects) or g.objects[0] == g.objects[1]):
            _fail(where, f"gaps[{i}].objects", g.objects, f"name two different objects of {sorted(objs)}")
        width = gap_geometry(objs[g.objects[0]], objs[g.objects[1]])[2]
        if not 2 * ROBOT_RADIUS + 0.1 <= width <= 2.0:
            _fail(where, f"gaps[{i}].objects", g.objects,
                  f"the passage is {width:.2f} m wide; a gap must be "
                  f"{2 * ROBOT_RADIUS + 0.1:.2f}..2.0 m wide")


def gap_geometry(a: SceneObject, b: SceneObject) -> tuple[np.ndarray, np.ndarray, float]:
    """Centre, unit crossing normal and width of the passage between objects ``a`` and ``b``.

    The centre is midway between the surface point of each object nearest to the other's
    centre; the normal is perpendicular to the line joining the two objects.
    """
    pa = a.shape2d().nearest_point(np.asarray(b.pos, dtype=float))
    pb = b.shape2d().nearest_point(np.asarray(a.pos, dtype=float))
    center = (pa + pb) / 2.0
    axis = np.subtract(b.pos, a.pos)
    axis = axis / np.linalg.norm(axis)
    normal = np.array([-axis[1], axis[0]])
    return center, normal, float(np.linalg.norm(pb - pa))


# -- loading -----------------------------------------------------------------------------

_KINDS = {
    "walls": (Wall, {"start", "end"}),
    "doorways": (Doorway, {"wall", "offset"}),
    "objects": (SceneObject, {"shape", "pos"}),
    "docking_tables": (DockingTable, {"pos"}),
    "gaps": (Gap, {"objects"}),
}


def _tuplify(v):
    return tuple(_tuplify(x) for x in v) if isinstance(v, list) else v


def scenario_from_dict(data: dict, source: str = "<dict>") -> Scenario:
    """Build a :class:`Scenario` from parsed JSON, naming the bad field on error."""
    if not isinstance(data, dict):
        raise ValueError(f"scenario {source}: expected a JSON object, got {type(data).__name__}")
    known = {"name", "bounds", "description", *_KINDS}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"scenario {source}: unknown field(s) {unknown}; known fields: {sorted(known)}")
    for key in ("name", "bounds"):
        if key not in data:
            raise ValueError(f"scenario {source}: missing required field {key!r}")
    bounds = data["bounds"]
    if not (isinstance(bounds, list) and len(bounds) == 4):
        raise ValueError(f"scenario {source}: invalid bounds={bounds!r}; expected [xmin, ymin, xmax, ymax]")
    kwargs: dict = {"name": str(data["name"]), "bounds": tuple(bounds),
                    "description": str(data.get("description", ""))}
    for kind, (cls, required) in _KINDS.items():
        items = []
        if not isinstance(data.get(kind, []), list):
            raise ValueError(f"scenario {source}: {kind} must be a list of objects, got {data[kind]!r}")
        for i, raw in enumerate(data.get(kind, [])):
            if not isinstance(raw, dict):
                raise ValueError(f"scenario {source}: {kind}[{i}] must be an object, got {raw!r}")
            fields = set(cls.__dataclass_fields__)
            bad = sorted(set(raw) - fields)
            if bad:
                raise ValueError(f"scenario {source}: unknown field(s) {bad} in {kind}[{i}]; "
                                 f"allowed: {sorted(fields)}")
            missing = sorted(({"id"} | required) - set(raw))
            if missing:
                raise ValueError(f"scenario {source}: {kind}[{i}] misses field(s) {missing}")
            try:
                items.append(cls(**{k: _tuplify(v) for k, v in raw.items()}))
            except TypeError as exc:
                raise ValueError(f"scenario {source}: {kind}[{i}]: {exc}") from None
        kwargs[kind] = tuple(items)
    try:
        return Scenario(**kwargs)
    except ValueError as exc:
        raise ValueError(f"{exc} (in {source})") from None
    except TypeError as exc:  # a non-numeric value where a number belongs
        msg = str(exc)
        raise ValueError(f"{msg} (in {source})" if msg.startswith("scenario ")
                         else f"scenario {source}: {msg}") from None


def bundled_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``assets/indoor/scenarios``."""
    return sorted(p.stem for p in (assets_dir() / "indoor" / "scenarios").glob("*.json"))


def load_scenario(name_or_path: str | Path | Scenario | dict) -> Scenario:
    """Load a bundled scenario by name (``"office"``), a JSON file or a dict in the JSON schema,
    or pass a :class:`Scenario` through."""
    if isinstance(name_or_path, Scenario):
        return name_or_path
    if isinstance(name_or_path, dict):
        return scenario_from_dict(name_or_path)
    if not isinstance(name_or_path, (str, Path)):
        raise TypeError(f"scenario={name_or_path!r} ({type(name_or_path).__name__}) must be a bundled "
                        f"scenario name {bundled_scenarios()}, a path to a .json file, a dict or a Scenario")
    path = Path(name_or_path)
    if path.suffix != ".json":
        if str(name_or_path) not in bundled_scenarios():
            raise ValueError(
                f"scenario={name_or_path!r} is neither a bundled scenario {bundled_scenarios()} "
                "nor a path to a .json file"
            )
        path = asset_path("indoor", "scenarios", f"{name_or_path}.json")
    if not path.is_file():
        raise FileNotFoundError(f"scenario file {str(path)!r} does not exist")
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ValueError(f"scenario {str(path)!r} is not UTF-8 text ({exc}); save it as UTF-8 JSON") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"scenario {str(path)!r} is not valid JSON: {exc}") from None
    return scenario_from_dict(data, source=repr(str(path)))


def save_scenario(sc: Scenario, path: str | Path) -> Path:
    """Write ``sc`` as JSON (atomically: a temporary file renamed into place)."""
    return atomic_write(path, json.dumps(sc.to_dict(), indent=2))


# -- random scenarios --------------------------------------------------------------------


def random_scenario(
    seed: int | None = None,
    size: tuple[float, float] = (10.0, 8.0),
    n_objects: int = 5,
    docking_table: bool = True,
    gap: bool = True,
    max_tries: int = 200,
) -> Scenario:
    """A seeded random scenario: an outer room split by a wall with a doorway, objects,
    optionally a docking table and a gap between two pillars.

    Same ``seed``, same scenario. Objects keep at least a robot diameter of clearance from
    each other and from the walls so every free region stays reachable.
    """
    if seed is not None:
        seed = integer("seed", seed, low=0, fix="None or a non-negative integer")
    w, h = reals("size", size, 2, high=1000.0, fix="(width, height) in metres")
    if w < 6.0 or h < 5.0:
        raise ValueError(f"size={size!r} is too small for a random scenario; use at least (6.0, 5.0)")
    n_objects = integer("n_objects", n_objects, low=0, high=1000)
    max_tries = integer("max_tries", max_tries, low=1)
    docking_table, gap = flag("docking_table", docking_table), flag("gap", gap)
    rng = np.random.default_rng(seed)
    split = float(rng.uniform(0.4, 0.6) * w)
    walls = [
        Wall("south", (0.0, 0.0), (w, 0.0)),
        Wall("east", (w, 0.0), (w, h)),
        Wall("north", (w, h), (0.0, h)),
        Wall("west", (0.0, h), (0.0, 0.0)),
        Wall("partition", (split, 0.0), (split, h)),
    ]
    doorways = [Doorway("door", "partition", float(rng.uniform(1.5, h - 1.5)), float(rng.uniform(0.9, 1.2)))]
    base = Scenario("random", (0.0, 0.0, w, h), tuple(walls), tuple(doorways))
    placed: list[SceneObject] = []
    tables: list[DockingTable] = []
    gaps: list[Gap] = []
    margin = 2 * ROBOT_RADIUS + 0.3

    def free(shape, extra=0.0) -> bool:
        shapes = base.obstacles() + [o.shape2d() for o in placed] + [d for t in tables for d in t.leg_discs()]
        r = shape.radius if hasattr(shape, "radius") else 0.0
        return float(clearance(shapes, np.asarray(shape.center))) > r + margin + extra

    def door_clear(c, r) -> bool:
        for d in doorways:
            wall = next(wl for wl in walls if wl.id == d.wall)
            dc = np.asarray(wall.start) + d.offset * wall.direction
            if np.linalg.norm(np.asarray(c) - dc) < r + 1.5:
                return False
        return True

    tries = 0
    if docking_table:
        while tries < max_tries:
            tries += 1
            t = DockingTable("table", (float(rng.uniform(1.5, w - 1.5)), float(rng.uniform(1.5, h - 1.5))),
                             float(rng.uniform(-np.pi, np.pi)))
            disc = Disc2D(t.pos, math.hypot(*t.size))
            if free(disc, 0.5) and door_clear(t.pos, disc.r):
                tables.append(t)
                break
    if gap:
        while tries < 2 * max_tries:
            tries += 1
            c = np.array([rng.uniform(1.5, w - 1.5), rng.uniform(1.5, h - 1.5)])
            ang = float(rng.uniform(-np.pi, np.pi))
            axis = np.array([math.cos(ang), math.sin(ang)])
            width = float(rng.uniform(0.75, 0.95))
            r = 0.25
            pa, pb = c - axis * (width / 2 + r), c + axis * (width / 2 + r)
            a = SceneObject("pillar_a", "cylinder", tuple(pa.tolist()), radius=r, height=1.0)
            b = SceneObject("pillar_b", "cylinder", tuple(pb.tolist()), radius=r, height=1.0)
            if free(Disc2D(tuple(c.tolist()), width / 2 + 2 * r), 0.1) and door_clear(c, width):
                placed += [a, b]
                gaps.append(Gap("gap", ("pillar_a", "pillar_b")))
                break
    k = 0
    while k < n_objects and tries < 4 * max_tries:
        tries += 1
        pos = (float(rng.uniform(1.0, w - 1.0)), float(rng.uniform(1.0, h - 1.0)))
        if rng.random() < 0.5:
            o = SceneObject(f"obj_{k}", "box", pos, float(rng.uniform(-np.pi, np.pi)),
                            (float(rng.uniform(0.2, 0.5)), float(rng.uniform(0.2, 0.5))),
                            height=float(rng.uniform(0.5, 1.2)))
        else:
            o = SceneObject(f"obj_{k}", "cylinder", pos, radius=float(rng.uniform(0.15, 0.4)),
                            height=float(rng.uniform(0.5, 1.2)))
        shape = o.shape2d()
        if free(Disc2D(pos, shape.radius), 0.2) and door_clear(pos, shape.radius):
            placed.append(o)
            k += 1
    return Scenario(
        f"random_{seed}",
        (0.0, 0.0, w, h),
        tuple(walls),
        tuple(doorways),
        tuple(placed),
        tuple(tables),
        tuple(gaps),
        description=f"random_scenario(seed={seed}, size={size})",
    )
