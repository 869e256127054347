"""`make_method(cfg)`: the loss set named by `cfg.method`, from the method table of `harc_marl.config`
(DESIGN §3, §4)."""

from __future__ import annotations

import importlib

from harc_marl.config import METHOD_TABLE, AgentConfig, ignored_fields

# HARC's losses by the critic they train (DESIGN §3.3): per-agent critics (the default) or the joint one
HARC_LOSSES = {"agents": "harc_marl.agents.independent:IndependentHARC", "joint": "harc_marl.agents.harc:HARC"}


def make_method(cfg: AgentConfig):
    info = METHOD_TABLE.get(cfg.method)
    if info is None:
        raise ValueError(f"unknown method {cfg.method!r}; known: {', '.join(METHOD_TABLE)}")
    for field, value in info.presets:
        if getattr(cfg, field) != value:
            raise ValueError(f"method {cfg.method!r} is defined with {field}={value!r} (the trainers set it)")
    losses = HARC_LOSSES[cfg.critic] if info.losses == "harc" else info.losses
    module, name = losses.split(":")
    method = getattr(importlib.import_module(module), name)(**dict(info.kwargs))
    if hasattr(method, "configure"):
        method.configure(cfg)
    defaults = AgentConfig()
    for flag in ignored_fields(cfg):  # a choice the method has no place for is an error
        if getattr(cfg, flag) != getattr(defaults, flag):
            raise ValueError(f"{flag}={getattr(cfg, flag)!r} does not apply to method {cfg.method!r}")
    return method
