"""The arena: floor, table, lights and fixed cameras, as a `dm_control.mjcf` root (DESIGN §2.1)."""

from __future__ import annotations

from dataclasses import dataclass

from dm_control import mjcf

from envs.geometry import look_at_xyaxes

# Collision groups (contype / conaffinity bit masks): the arm's links touch the world and the props
# but not each other; fingers and props touch everything.
WORLD_CONTYPE, WORLD_CONAFFINITY = 1, 3
ARM_CONTYPE, ARM_CONAFFINITY = 2, 0
STIFF_SOLREF = "0.01 1"
STIFF_SOLIMP = "0.95 0.99 0.001"


@dataclass(frozen=True)
class CameraSpec:
    """A fixed world camera: name, position, the point it looks at, vertical field of view (deg)."""

    name: str
    pos: tuple[float, float, float]
    target: tuple[float, float, float]
    fovy: float = 45.0


@dataclass(frozen=True)
class TableSpec:
    """Table top (its surface is z = 0 in the world); the robot base sits at the origin."""

    center_xy: tuple[float, float] = (0.4, 0.0)
    half_size_xy: tuple[float, float] = (0.6, 0.65)
    thickness: float = 0.04


def build_arena(cameras: list[CameraSpec], table: TableSpec = TableSpec(), name: str = "arena") -> mjcf.RootElement:
    """World with physics options, a table whose top is z = 0, lights and the given fixed cameras."""
    root = mjcf.RootElement(model=name)
    root.compiler.angle = "radian"
    root.option.timestep = 0.002
    root.option.integrator = "implicitfast"
    root.option.cone = "elliptic"
    root.option.noslip_iterations = 5
    root.size.memory = "20M"
    vis = root.visual
    getattr(vis, "global").offwidth = 640
    getattr(vis, "global").offheight = 480
    vis.quality.shadowsize = 2048
    vis.headlight.ambient = (0.35, 0.35, 0.35)
    vis.headlight.diffuse = (0.4, 0.4, 0.4)
    vis.headlight.specular = (0.1, 0.1, 0.1)

    root.asset.add(
        "texture",
        name="grid",
        type="2d",
        builtin="checker",
        width=256,
        height=256,
        rgb1=(0.32, 0.34, 0.38),
        rgb2=(0.28, 0.30, 0.34),
    )
    root.asset.add("material", name="floor", texture="grid", texrepeat=(8, 8), reflectance=0.0)
    root.asset.add("material", name="table", rgba=(0.62, 0.52, 0.42, 1.0), specular=0.1)

    wb = root.worldbody
    wb.add(
        "light", name="key", pos=(0.6, -0.6, 1.8), dir=(-0.2, 0.3, -1.0), diffuse=(0.55, 0.55, 0.55), castshadow=True
    )
    wb.add(
        "light", name="fill", pos=(-0.4, 0.8, 1.6), dir=(0.4, -0.4, -1.0), diffuse=(0.25, 0.25, 0.25), castshadow=False
    )
    floor_z = -0.75
    wb.add(
        "geom",
        name="floor",
        type="plane",
        size=(3, 3, 0.1),
        pos=(0, 0, floor_z),
        material="floor",
        contype=WORLD_CONTYPE,
        conaffinity=WORLD_CONAFFINITY,
    )
    cx, cy = table.center_xy
    hx, hy = table.half_size_xy
    wb.add(
        "geom",
        name="table_top",
        type="box",
        size=(hx, hy, table.thickness / 2),
        pos=(cx, cy, -table.thickness / 2),
        material="table",
        friction=(0.8, 0.005, 0.0001),
        contype=WORLD_CONTYPE,
        conaffinity=WORLD_CONAFFINITY,
        solref=STIFF_SOLREF,
        solimp=STIFF_SOLIMP,
    )
    leg_h = (-floor_z - table.thickness) / 2
    for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        wb.add(
            "geom",
            name=f"table_leg{i}",
            type="box",
            size=(0.03, 0.03, leg_h),
            pos=(cx + sx * (hx - 0.05), cy + sy * (hy - 0.05), floor_z + leg_h),
            material="table",
            contype=0,
            conaffinity=0,
        )
    for cam in cameras:
        wb.add("camera", name=cam.name, pos=cam.pos, xyaxes=look_at_xyaxes(cam.pos, cam.target), fovy=cam.fovy)
    return root
