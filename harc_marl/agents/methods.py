"""The method table (docs/design.md §3, §4): each method's loss class, label, trainer CLI and presets, and the
one resolver of presets that the CLIs, run configs and `make_method` use.

A method is a loss class on the shared core (`core.AgentCore`) with constructor arguments and the config
fields it is defined with (its presets). A field its losses never read must keep its default: a choice a
method has no place for is an error, never silently ignored.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from harc_marl.agents.harc import HARC
from harc_marl.agents.harc_joint import JointHARC
from harc_marl.agents.hilserl import HILSERL
from harc_marl.config import METHODS, AgentConfig


@dataclass(frozen=True)
class MethodInfo:
    """One row of the method table."""

    cls: type  # the loss set
    label: str  # name in tables and plots
    cli: str  # the trainer module that trains it: "harc" or "hilserl"
    kwargs: tuple[tuple[str, Any], ...] = ()  # constructor arguments of the loss class
    presets: tuple[tuple[str, Any], ...] = ()  # AgentConfig fields the method is defined with

    @property
    def norm(self) -> str | None:
        """The norm the method is defined with, if it presets one (docs/design.md §4: HIL-SERL's LayerNorm)."""
        return dict(self.presets).get("norm")

    def losses(self):
        return self.cls(**dict(self.kwargs))


# the paper's form (docs/design.md §3.3): every open choice pinned, whatever HARC's defaults become
PAPER_CHOICES: tuple[tuple[str, Any], ...] = (
    ("grasp_value_coef", 1.0),
    ("arm_grasp_value_coef", 1.0),
    ("joint", {}),  # every joint option at its default: JointOptions() is the paper's form
    ("critic_trunk", "separate"),
    ("gripper_update_every", 0),
    ("gripper_collect", "sample"),
    ("gripper_joint_obs", False),
    ("target_entropy_d", 0.1),
    ("norm", "rms"),
)

METHOD_TABLE: dict[str, MethodInfo] = {
    "harc": MethodInfo(HARC, "HARC", "harc"),
    "hilserl": MethodInfo(HILSERL, "HIL-SERL", "hilserl", presets=(("norm", "layer"),)),
    # ablations of HARC's default: one head on r_task + r_grasp; the task head alone (at lambda_g 0 the grasp
    # head steers neither actor, it only trains the shared encoder beside the task head); LayerNorm everywhere
    "harc_no_hra": MethodInfo(HARC, "HARC w/o HRA", "harc", (("decomposed", False),)),
    "harc_no_grasp": MethodInfo(HARC, "HARC w/o grasp head", "harc", (("grasp_head", False),)),
    "harc_layernorm": MethodInfo(HARC, "HARC LayerNorm", "harc", presets=(("norm", "layer"),)),
    # the paper's centralized critic on the joint action, with HARC's other defaults, with one head, as the paper
    "harc_joint": MethodInfo(JointHARC, "HARC joint critic", "harc"),
    "harc_joint_no_hra": MethodInfo(JointHARC, "HARC joint critic w/o HRA", "harc", (("decomposed", False),)),
    "harc_paper": MethodInfo(JointHARC, "HARC (paper)", "harc", presets=PAPER_CHOICES),
}
assert tuple(METHOD_TABLE) == METHODS, "harc_marl.config.METHODS names the table's methods, in its order"


def method_info(name: str) -> MethodInfo:
    info = METHOD_TABLE.get(name)
    if info is None:
        raise ValueError(f"unknown method {name!r}; known: {', '.join(METHOD_TABLE)}")
    return info


def apply_presets(agent: AgentConfig) -> AgentConfig:
    """`agent` with the fields its method is defined with set to their presets."""
    return dataclasses.replace(agent, **dict(method_info(agent.method).presets))


def preset_conflicts(agent: AgentConfig, explicit: set[str] | frozenset[str]) -> list[str]:
    """The explicitly set fields that contradict the method's presets, as 'name=value (method: preset)'."""
    presets = dict(method_info(agent.method).presets)
    return [
        f"{k}={getattr(agent, k)!r} (method {agent.method!r} is defined with {v!r})"
        for k, v in presets.items()
        if k in explicit and getattr(agent, k) != v
    ]


def methods_of(cli: str) -> tuple[str, ...]:
    """The methods a trainer CLI trains, its own method first."""
    return tuple(m for m, info in METHOD_TABLE.items() if info.cli == cli)


def ignored_fields(agent: AgentConfig) -> tuple[str, ...]:
    """The AgentConfig fields `agent`'s losses never read (they must keep their defaults)."""
    return method_info(agent.method).losses().ignored_fields


def make_method(cfg: AgentConfig):
    """The loss set of `cfg.method`, configured; refuses a config that contradicts its presets or sets a
    field the losses never read."""
    info = method_info(cfg.method)
    for field, value in info.presets:
        if getattr(cfg, field) != value:
            raise ValueError(f"method {cfg.method!r} is defined with {field}={value!r} (the trainers set it)")
    method = info.losses()
    method.configure(cfg)
    defaults = AgentConfig()
    for flag in method.ignored_fields:  # a choice the method has no place for is an error
        if flag == "joint" and cfg.joint:
            given = ", ".join(f"{k}={v!r}" for k, v in cfg.joint.items())
            raise ValueError(f"{given} (joint options) does not apply to method {cfg.method!r}: it has no joint critic")
        if getattr(cfg, flag) != getattr(defaults, flag):
            raise ValueError(f"{flag}={getattr(cfg, flag)!r} does not apply to method {cfg.method!r}")
    return method
