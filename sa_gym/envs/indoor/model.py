"""Scenario -> MjSpec -> MjModel, as a pure function.

:func:`build_spec` loads ``assets/indoor/scene.xml`` (which includes the robot MJCF) and adds
the scenario's walls (cut at doorways), objects and docking tables as named static geoms of
the ``static_collision`` class; nothing is string-templated. Every element is named
(``wall:<piece>``, ``object:<id>``, ``table:<id>:leg<k>``...).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from sa_gym.envs.indoor.scenario import TABLE_LEG_RADIUS, Scenario
from sa_gym.paths import asset_path

#: geom group of everything the laser sees (walls, objects, table legs)
LASER_GROUP = 1


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)]


def build_spec(scenario: Scenario) -> mujoco.MjSpec:
    """A fresh :class:`mujoco.MjSpec` of the scene with ``scenario`` added."""
    spec = mujoco.MjSpec.from_file(str(asset_path("indoor", "scene.xml")))
    world = spec.worldbody
    static = spec.find_default("static_collision")

    for w in scenario.wall_pieces():
        box = w.box()
        world.add_geom(
            name=f"wall:{w.id}",
            default=static,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[box.half[0], box.half[1], w.height / 2.0],
            pos=[box.center[0], box.center[1], w.height / 2.0],
            quat=_yaw_quat(box.yaw),
            material="wall_mat",
        )
    for o in scenario.objects:
        if o.shape == "box":
            world.add_geom(
                name=f"object:{o.id}",
                default=static,
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[o.size[0], o.size[1], o.height / 2.0],
                pos=[o.pos[0], o.pos[1], o.height / 2.0],
                quat=_yaw_quat(o.yaw),
                material="object_mat",
            )
        else:
            world.add_geom(
                name=f"object:{o.id}",
                default=static,
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[o.radius, o.height / 2.0, 0.0],
                pos=[o.pos[0], o.pos[1], o.height / 2.0],
                material="object_mat",
            )
    for t in scenario.docking_tables:
        world.add_geom(
            name=f"table:{t.id}:top",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[t.size[0], t.size[1], 0.02],
            pos=[t.pos[0], t.pos[1], t.height - 0.02],
            quat=_yaw_quat(t.yaw),
            contype=0,
            conaffinity=0,
            group=2,
            material="table_mat",
        )
        for k, (x, y) in enumerate(t.leg_centers().tolist()):
            world.add_geom(
                name=f"table:{t.id}:leg{k}",
                default=static,
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[TABLE_LEG_RADIUS, (t.height - 0.04) / 2.0, 0.0],
                pos=[x, y, (t.height - 0.04) / 2.0],
                material="table_mat",
            )

    xmin, ymin, xmax, ymax = scenario.bounds
    extent = max(xmax - xmin, ymax - ymin) / 2.0 + 0.5
    fovy = 45.0
    world.add_camera(
        name="overview",
        pos=[(xmin + xmax) / 2.0, (ymin + ymax) / 2.0, extent / math.tan(math.radians(fovy / 2.0))],
        quat=[1.0, 0.0, 0.0, 0.0],
        fovy=fovy,
    )
    robot = spec.body("robot")
    robot.add_camera(name="chase", pos=[-2.5, 0.0, 2.5], xyaxes=[0, -1, 0, 0.7, 0, 0.7])
    spec.modelname = f"indoor_{scenario.name}"
    return spec


def build_model(scenario: Scenario) -> mujoco.MjModel:
    """Compile the MuJoCo model of ``scenario`` (pure: same scenario, same model)."""
    return build_spec(scenario).compile()


def laser_geomgroup() -> np.ndarray:
    """The ``geomgroup`` mask for :func:`mujoco.mj_multiRay`: only the laser-visible group."""
    mask = np.zeros(6, dtype=np.uint8)
    mask[LASER_GROUP] = 1
    return mask
