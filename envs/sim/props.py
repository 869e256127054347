"""Props as `dm_control.mjcf` parts: free objects and visual target markers (DESIGN §2.1)."""

from __future__ import annotations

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
