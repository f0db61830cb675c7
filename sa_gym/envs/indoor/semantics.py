"""Semantic components of a scenario and their intentional target points (Gao et al. 2016, 3.2).

* doorway -> its centre point;
* object and wall segment -> their surface point nearest to the robot centre;
* docking table -> the centre of the docking area (under the table);
* gap -> its centre (midway between the two objects' facing surfaces).

:class:`SemanticMap` holds every component of a scenario in a fixed order and computes all
target points at once (vectorised; this runs every control step), in the map frame or in the
robot frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sa_gym.envs.indoor.geometry import Box2D, Disc2D, Shape2D
from sa_gym.envs.indoor.scenario import Scenario, gap_geometry

COMPONENT_TYPES = ("doorway", "object", "wall", "docking", "gap")


@dataclass(frozen=True)
class Component:
    """One semantic component.

    ``shape`` is the surface whose nearest point is the target (objects, walls); ``point`` the
    fixed target point (doorways, docking areas, gaps). ``normal`` is the crossing direction of
    a doorway or gap, ``axis`` the wall direction or the table's long axis, ``width`` the
    opening width (doorway, gap) and ``length`` the wall length.
    """

    id: str
    type: str
    shape: Shape2D | None = None
    point: tuple[float, float] | None = None
    normal: tuple[float, float] | None = None
    axis: tuple[float, float] | None = None
    width: float = 0.0
    length: float = 0.0
    yaw: float = 0.0


def scenario_components(sc: Scenario) -> list[Component]:
    """Every semantic component of ``sc``: doorways, objects, wall pieces, tables, gaps."""
    comps: list[Component] = []
    walls = {w.id: w for w in sc.walls}
    for d in sc.doorways:
        w = walls[d.wall]
        c = np.asarray(w.start) + d.offset * w.direction
        n = np.array([-w.direction[1], w.direction[0]])
        comps.append(Component(d.id, "doorway", point=tuple(c.tolist()), normal=tuple(n.tolist()),
                               axis=tuple(w.direction.tolist()), width=d.width))
    for o in sc.objects:
        comps.append(Component(o.id, "object", shape=o.shape2d(), point=None, yaw=o.yaw))
    for w in sc.wall_pieces():
        if w.length < 0.5:
            continue
        n = np.array([-w.direction[1], w.direction[0]])
        comps.append(Component(w.id, "wall", shape=w.box(), normal=tuple(n.tolist()),
                               axis=tuple(w.direction.tolist()), length=w.length,
                               yaw=math.atan2(w.direction[1], w.direction[0])))
    for t in sc.docking_tables:
        axis = (math.cos(t.yaw), math.sin(t.yaw))
        comps.append(Component(t.id, "docking", point=tuple(t.pos), axis=axis, yaw=t.yaw,
                               width=2 * min(t.size)))
    for g in sc.gaps:
        c, n, width = gap_geometry(sc.object(g.objects[0]), sc.object(g.objects[1]))
        comps.append(Component(g.id, "gap", point=tuple(c.tolist()), normal=tuple(n.tolist()),
                               axis=(float(n[1]), float(-n[0])), width=width))
    return comps


class SemanticMap:
    """All components of a scenario with vectorised target-point queries."""

    def __init__(self, scenario: Scenario):
        self.components = scenario_components(scenario)
        self.ids = [c.id for c in self.components]
        self.types = [c.type for c in self.components]
        self.index = {c.id: i for i, c in enumerate(self.components)}
        n = len(self.components)
        self._fixed = np.zeros((n, 2))
        self._is_fixed = np.zeros(n, dtype=bool)
        # Every surface is a rounded rectangle: centre, yaw, half extents h, rounding radius r
        # (walls and boxes: r = 0; cylinders: h = 0), so one vectorised pass serves all.
        rows, geo = [], []
        for i, c in enumerate(self.components):
            if c.point is not None:
                self._fixed[i] = c.point
                self._is_fixed[i] = True
            elif isinstance(c.shape, Box2D):
                rows.append(i)
                geo.append((*c.shape.center, math.cos(c.shape.yaw), math.sin(c.shape.yaw), *c.shape.half, 0.0))
            elif isinstance(c.shape, Disc2D):
                rows.append(i)
                geo.append((*c.shape.center, 1.0, 0.0, 0.0, 0.0, c.shape.r))
        self._rows = np.array(rows, dtype=int)
        g = np.array(geo, dtype=float).reshape(-1, 7)
        self._cx, self._cy, self._cos, self._sin, self._hx, self._hy, self._r = (g[:, k].copy() for k in range(7))
        self._boxlike = self._r == 0.0
        # the same quantities stacked (x row, y row) for target_points_map's few operations
        c, s = self._cos, self._sin
        self._c_xy = np.stack([self._cx, self._cy])
        self._h_xy = np.stack([self._hx, self._hy])
        self._neg_h_xy = -self._h_xy
        self._s_pm = np.stack([s, -s])  # local frame: (dx c + dy s, dy c + dx (-s))
        self._cs = np.stack([c, s])  # map frame: (cx + qx c + qy (-s), cy + qx s + qy c)
        self._ms_c = np.stack([-s, c])
        # per component, Python floats for target_point_xy: the fixed point, or the geometry
        self._scalar: list[tuple[float, ...]] = [tuple(self._fixed[i].tolist()) for i in range(n)]
        for j, i in enumerate(self._rows.tolist()):
            self._scalar[i] = tuple(g[j].tolist())

    def __len__(self) -> int:
        return len(self.components)

    def target_points_map(self, p: np.ndarray) -> np.ndarray:
        """Map-frame target point of every component for robot position ``p``, shape (M, 2).

        Runs every control step, so it is written for few numpy calls on small arrays: the x
        and y rows of each quantity stacked, every element the arithmetic of
        :meth:`target_points_map_batch` (the same products and sums in the same order, ``a -
        b`` as ``a + (-b)``, which IEEE arithmetic makes the same number).
        """
        out = self._fixed.copy()
        if len(self._rows):
            d = np.asarray(p, dtype=float)[:2, None] - self._c_xy  # (dx, dy)
            local = d * self._cos + d[::-1] * self._s_pm  # (lx, ly)
            q = np.minimum(np.maximum(local, self._neg_h_xy), self._h_xy)
            e = local - q
            e2 = e * e
            n = np.sqrt(e2[0] + e2[1])
            scale = self._r / np.maximum(n, 1e-9)
            push = e * scale  # push out by the rounding radius
            far = n > 1e-9
            if np.count_nonzero(far) != len(n):  # (almost) on a surface, or inside a footprint
                push[0] = np.where(far, push[0], self._r)
                inside = (n == 0.0) & self._boxlike
                q = q + push
                if inside.any():  # robot centre inside a footprint: project onto the nearest face
                    lx, ly, hx, hy = local[0], local[1], self._hx, self._hy
                    face_x = inside & (hx - np.abs(lx) <= hy - np.abs(ly))
                    face_y = inside & ~face_x
                    q[0] = np.where(face_x, np.where(lx < 0, -hx, hx), q[0])
                    q[1] = np.where(face_y, np.where(ly < 0, -hy, hy), q[1])
            else:
                q = q + push
            out[self._rows] = ((self._c_xy + q[0] * self._cs) + q[1] * self._ms_c).T
        return out

    def target_point_xy(self, k: int, x: float, y: float) -> tuple[float, float]:
        """Map-frame target point of component ``k`` for robot position ``(x, y)``: the numbers
        of row ``k`` of :meth:`target_points_map`, by the same operations on Python floats (a
        step needs its target's point every time, the others' only when asked)."""
        g = self._scalar[k]
        if len(g) == 2:
            return g  # type: ignore[return-value]
        cx, cy, c, s, hx, hy, r = g
        dx, dy = x - cx, y - cy
        lx, ly = dx * c + dy * s, dy * c + dx * -s
        qx, qy = min(max(lx, -hx), hx), min(max(ly, -hy), hy)
        ex, ey = lx - qx, ly - qy
        n = math.sqrt(ex * ex + ey * ey)
        scale = r / max(n, 1e-9)
        if n > 1e-9:
            qx, qy = qx + ex * scale, qy + ey * scale
        else:  # (almost) on a surface, or inside a footprint
            qx, qy = qx + r, qy + ey * scale
            if n == 0.0 and r == 0.0:  # inside: onto the nearest face
                if hx - abs(lx) <= hy - abs(ly):
                    qx = -hx if lx < 0 else hx
                else:
                    qy = -hy if ly < 0 else hy
        return (cx + qx * c) + qy * -s, (cy + qx * s) + qy * c

    def target_points_map_batch(self, p: np.ndarray) -> np.ndarray:
        """:meth:`target_points_map` for ``n`` robot positions ``p`` (n, 2) at once, (n, M, 2).

        The same elementwise arithmetic, broadcast over the positions, so row ``i`` equals
        ``target_points_map(p[i])`` exactly (the native vector env relies on it).
        """
        p = np.asarray(p, dtype=float)
        out = np.empty((len(p), *self._fixed.shape))
        out[:] = self._fixed
        if len(self._rows):
            c, s, hx, hy, r = self._cos, self._sin, self._hx, self._hy, self._r
            dx = p[:, 0:1] - self._cx
            dy = p[:, 1:2] - self._cy
            lx = dx * c + dy * s
            ly = dy * c - dx * s
            qx = np.minimum(np.maximum(lx, -hx), hx)
            qy = np.minimum(np.maximum(ly, -hy), hy)
            ex, ey = lx - qx, ly - qy
            n = np.sqrt(ex * ex + ey * ey)
            scale = r / np.maximum(n, 1e-9)
            qx = qx + np.where(n > 1e-9, ex * scale, r)
            qy = qy + ey * scale
            inside = (n == 0.0) & self._boxlike
            if inside.any():
                face_x = inside & (hx - np.abs(lx) <= hy - np.abs(ly))
                face_y = inside & ~face_x
                qx = np.where(face_x, np.where(lx < 0, -hx, hx), qx)
                qy = np.where(face_y, np.where(ly < 0, -hy, hy), qy)
            out[:, self._rows, 0] = self._cx + qx * c - qy * s
            out[:, self._rows, 1] = self._cy + qx * s + qy * c
        return out

    def target_point_map(self, component_id: str, p: np.ndarray) -> np.ndarray:
        """Map-frame target point of one component."""
        c = self.components[self.index[component_id]]
        if c.point is not None:
            return np.asarray(c.point, dtype=float)
        return c.shape.nearest_point(p)


def to_robot_frame(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Map-frame points (n, 2) -> robot frame of ``pose = (x, y, yaw)``: ``(dx c + dy s, dy c -
    dx s)``, computed as ``(dx c + dy s, dy c + dx (-s))`` (the same numbers) in few operations."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = np.asarray(points, dtype=float) - np.asarray(pose, dtype=float)[:2]
    return d * c + d[..., ::-1] * np.array([s, -s])
