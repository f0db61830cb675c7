"""Planar geometry of indoor scenarios: oriented boxes and discs in the map frame.

Pure numpy helpers shared by the scenario validation, the spawn sampler, the semantic
components (nearest surface points) and the task success tests. Everything is 2D: the map
frame has x east, y north, yaw counter-clockwise from x.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def rot(yaw: float) -> np.ndarray:
    """2x2 rotation matrix of angle ``yaw`` (radians)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def wrap_angle(a):
    """Wrap an angle (or array of angles) to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class Box2D:
    """An oriented rectangle: centre, yaw and half extents (hx along its own x)."""

    center: tuple[float, float]
    yaw: float
    half: tuple[float, float]

    def nearest_point(self, p: np.ndarray) -> np.ndarray:
        """Nearest point of the rectangle's boundary to ``p`` (shape (2,) or (n, 2))."""
        p = np.asarray(p, dtype=float)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        d = p - np.asarray(self.center)
        lx = d[..., 0] * c + d[..., 1] * s
        ly = -d[..., 0] * s + d[..., 1] * c
        hx, hy = self.half
        qx = np.clip(lx, -hx, hx)
        qy = np.clip(ly, -hy, hy)
        inside = (np.abs(lx) < hx) & (np.abs(ly) < hy)
        if np.any(inside):
            # Inside: project onto the nearest face.
            to_x = hx - np.abs(lx)
            to_y = hy - np.abs(ly)
            use_x = inside & (to_x <= to_y)
            use_y = inside & ~(to_x <= to_y)
            qx = np.where(use_x, np.sign(lx) * hx + (lx == 0) * hx, qx)
            qy = np.where(use_y, np.sign(ly) * hy + (ly == 0) * hy, qy)
        wx = self.center[0] + qx * c - qy * s
        wy = self.center[1] + qx * s + qy * c
        return np.stack([wx, wy], axis=-1)

    def signed_distance(self, p: np.ndarray) -> np.ndarray:
        """Distance from ``p`` to the rectangle, negative inside."""
        p = np.asarray(p, dtype=float)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        d = p - np.asarray(self.center)
        lx = np.abs(d[..., 0] * c + d[..., 1] * s) - self.half[0]
        ly = np.abs(-d[..., 0] * s + d[..., 1] * c) - self.half[1]
        outside = np.hypot(np.maximum(lx, 0.0), np.maximum(ly, 0.0))
        inside = np.minimum(np.maximum(lx, ly), 0.0)
        return outside + inside

    @property
    def radius(self) -> float:
        """Radius of the circumscribed circle."""
        return math.hypot(*self.half)

    def query(self, x: float, y: float) -> tuple[float, float, float]:
        """Scalar fast path: (signed distance, nearest boundary point x, y) for one point."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = x - self.center[0], y - self.center[1]
        lx, ly = dx * c + dy * s, dy * c - dx * s
        hx, hy = self.half
        qx, qy = min(max(lx, -hx), hx), min(max(ly, -hy), hy)
        if qx == lx and qy == ly:  # inside
            if hx - abs(lx) <= hy - abs(ly):
                qx = -hx if lx < 0 else hx
            else:
                qy = -hy if ly < 0 else hy
            sd = -min(hx - abs(lx), hy - abs(ly))
        else:
            sd = math.hypot(lx - qx, ly - qy)
        return sd, self.center[0] + qx * c - qy * s, self.center[1] + qx * s + qy * c


@dataclass(frozen=True)
class Disc2D:
    """A disc: centre and radius."""

    center: tuple[float, float]
    r: float

    def nearest_point(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        d = p - np.asarray(self.center)
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        unit = np.where(n > 1e-12, d / np.maximum(n, 1e-12), np.array([1.0, 0.0]))
        return np.asarray(self.center) + self.r * unit

    def signed_distance(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        return np.linalg.norm(p - np.asarray(self.center), axis=-1) - self.r

    @property
    def radius(self) -> float:
        return self.r

    def query(self, x: float, y: float) -> tuple[float, float, float]:
        """Scalar fast path: (signed distance, nearest boundary point x, y) for one point."""
        dx, dy = x - self.center[0], y - self.center[1]
        n = math.hypot(dx, dy)
        if n < 1e-12:
            return -self.r, self.center[0] + self.r, self.center[1]
        return n - self.r, self.center[0] + self.r * dx / n, self.center[1] + self.r * dy / n


Shape2D = Box2D | Disc2D


def clearance(shapes: list[Shape2D], p: np.ndarray) -> np.ndarray:
    """Smallest signed distance from ``p`` (shape (2,) or (n, 2)) to any of ``shapes``."""
    p = np.asarray(p, dtype=float)
    if not shapes:
        return np.full(p.shape[:-1], np.inf)
    return np.min([s.signed_distance(p) for s in shapes], axis=0)


def segment_clearance(shapes: list[Shape2D], a, b, step: float = 0.05) -> float:
    """Smallest clearance along the segment a-b (sampled every ``step`` metres)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n = max(2, int(math.ceil(np.linalg.norm(b - a) / step)) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return float(np.min(clearance(shapes, a + t * (b - a))))
