"""Props as `dm_control.mjcf` parts: free objects and visual target markers (DESIGN §2.1)."""

from __future__ import annotations

import numpy as np
from dm_control import mjcf

from envs.sim.arena import STIFF_SOLIMP, STIFF_SOLREF


def tennis_ball(name: str = "ball", radius: float = 0.033, mass: float = 0.058) -> mjcf.RootElement:
    """A felt-yellow ball: rolling friction (condim 6), stiff contacts, geoms in the attachment frame."""
    root = mjcf.RootElement(model=name)
    root.worldbody.add(
        "geom",
        name="geom",
        type="sphere",
        size=(radius,),
        mass=mass,
        rgba=(0.82, 0.9, 0.2, 1.0),
        condim=6,
        friction=(1.0, 0.005, 0.0002),
        solref=STIFF_SOLREF,
        solimp=STIFF_SOLIMP,
        contype=1,
        conaffinity=3,
    )
    return root


def flat_marker(name: str = "marker", radius: float = 0.045, rgba=(0.95, 0.85, 0.1, 1.0)) -> mjcf.RootElement:
    """A thin, collision-free disc on the table that marks a target."""
    root = mjcf.RootElement(model=name)
    root.worldbody.add(
        "geom",
        name="disc",
        type="cylinder",
        size=(radius, 0.0008),
        pos=(0, 0, 0.0008),
        rgba=rgba,
        contype=0,
        conaffinity=0,
    )
    return root


def _free_object(name: str) -> mjcf.RootElement:
    root = mjcf.RootElement(model=name)
    root.compiler.angle = "radian"
    root.default.geom.contype = 1
    root.default.geom.conaffinity = 3
    root.default.geom.solref = STIFF_SOLREF
    root.default.geom.solimp = STIFF_SOLIMP
    return root


def banana(
    name: str = "banana",
    arc_radius: float = 0.12,
    arc_angle: float = 1.5,
    radius: float = 0.018,
    mass: float = 0.12,
    segments: int = 7,
) -> mjcf.RootElement:
    """A curved banana (~18 cm along its arc) of capsules on a circular arc in the x-y plane.

    The part's origin is the middle of the arc (the grasp point), the tangent there is +x and the
    banana curves toward +y; it rests on a table with its origin `radius` above the surface.
    """
    root = _free_object(name)
    root.asset.add("material", name="peel", rgba=(0.95, 0.82, 0.2, 1.0))
    angles = np.linspace(-arc_angle / 2, arc_angle / 2, segments + 1)
    pts = [(arc_radius * np.sin(a), arc_radius * (1 - np.cos(a)), 0.0) for a in angles]
    for k in range(segments):
        taper = 1.0 - 0.35 * (abs(k + 0.5 - segments / 2) / (segments / 2)) ** 2
        root.worldbody.add(
            "geom",
            name=f"seg{k}",
            type="capsule",
            fromto=(*pts[k], *pts[k + 1]),
            size=(radius * taper,),
            mass=mass / segments,
            material="peel",
            friction=(1.0, 0.005, 0.0002),
            condim=4,
        )
    return root


def pot(
    name: str = "pot",
    radius: float = 0.075,
    height: float = 0.08,
    wall: float = 0.005,
    handle_length: float = 0.09,
    handle_width: float = 0.032,
    handle_thickness: float = 0.008,
    mass: float = 0.25,
    segments: int = 16,
) -> mjcf.RootElement:
    """A metal pot with a flat oval handle pointing along the part's -x axis, origin at the bottom centre.

    The handle is a flat bar with rounded ends at rim height whose centre is `radius + handle_length / 2` from
    the pot's axis; its site `handle` marks the grasp point.
    """
    root = _free_object(name)
    root.asset.add("material", name="steel", rgba=(0.62, 0.64, 0.68, 1.0), specular=0.6, shininess=0.8)
    root.asset.add("material", name="grip", rgba=(0.12, 0.12, 0.13, 1.0))
    wb = root.worldbody
    wb.add(
        "geom",
        name="bottom",
        type="cylinder",
        size=(radius, wall),
        pos=(0, 0, wall),
        mass=0.4 * mass,
        material="steel",
        friction=(0.35, 0.005, 0.0001),
        priority=1,  # its friction, not the table's, sets the sliding friction
    )
    seg_half = np.pi * radius / segments
    for k in range(segments):
        a = 2 * np.pi * k / segments
        wb.add(
            "geom",
            name=f"wall{k}",
            type="box",
            size=(wall, seg_half + 0.001, height / 2 - wall),  # stands on the bottom: only the bottom
            pos=(radius * np.cos(a), radius * np.sin(a), height / 2 + wall),  # touches the table
            euler=(0, 0, a),
            mass=0.4 * mass / segments,
            material="steel",
        )
    hz = height - 0.012
    hx = -(radius + handle_length / 2 - 0.005)
    # flat oval: a flat bar with rounded ends (a box between two short cylinders)
    bar = handle_length / 2 - handle_width / 2
    wb.add(
        "geom",
        name="handle",
        type="box",
        size=(bar, handle_width / 2, handle_thickness / 2),
        pos=(hx, 0, hz),
        mass=0.2 * mass,
        material="grip",
        friction=(1.5, 0.01, 0.0002),
        condim=4,
    )
    for k, sign in enumerate((-1.0, 1.0)):
        wb.add(
            "geom",
            name=f"handle_end{k}",
            type="cylinder",
            size=(handle_width / 2, handle_thickness / 2),
            pos=(hx + sign * bar, 0, hz),
            mass=0.0,
            material="grip",
        )
    wb.add("site", name="handle", pos=(hx, 0, hz), size=(0.004,), group=5)
    return root


def cube(name: str, half: float, mass: float, rgba) -> mjcf.RootElement:
    """A solid cube with its origin at the centre."""
    root = _free_object(name)
    root.worldbody.add(
        "geom",
        name="geom",
        type="box",
        size=(half, half, half),
        mass=mass,
        rgba=rgba,
        friction=(1.0, 0.005, 0.0001),
        condim=4,
    )
    return root


def open_box(
    name: str = "container",
    inner_half: float = 0.065,
    height: float = 0.05,
    wall: float = 0.006,
    rgba=(0.25, 0.45, 0.7, 1.0),
) -> mjcf.RootElement:
    """A fixed open-top container (four walls standing on the table), origin at the floor centre."""
    root = mjcf.RootElement(model=name)
    wb = root.worldbody
    off = inner_half + wall
    for k, (x, y, sx, sy) in enumerate(
        (
            (off, 0, wall, off + wall),
            (-off, 0, wall, off + wall),
            (0, off, inner_half, wall),
            (0, -off, inner_half, wall),
        )
    ):
        wb.add(
            "geom",
            name=f"wall{k}",
            type="box",
            size=(sx, sy, height / 2),
            pos=(x, y, height / 2),
            rgba=rgba,
            contype=1,
            conaffinity=3,
            solref=STIFF_SOLREF,
            solimp=STIFF_SOLIMP,
        )
    wb.add(
        "geom",
        name="floor",
        type="box",
        size=(inner_half, inner_half, 0.0008),
        pos=(0, 0, 0.0008),
        rgba=(0.2, 0.3, 0.45, 1.0),
        contype=0,
        conaffinity=0,
    )
    return root
