"""Tiny hand-made agents and batches for the learner tests."""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from harc_marl.agents import AgentCore, AgentSpec
from harc_marl.agents.harc_joint import JointOptions
from harc_marl.config import AgentConfig

# trainer flags of a tiny, quiet run, shared by the tests that start the trainer
SMALL_RUN_FLAGS = [
    "--hidden-dim",
    "32",
    "--batch-size",
    "32",
    "--vector-features",
    "16",
    "--no-progress",
    "--threads",
    "1",
]

STATE_SPEC = AgentSpec(
    {"scene_state": (5,), "wrist_state": (4,), "proprio": (3,)},
    ("proprio", "scene_state", "wrist_state"),
    ("proprio", "wrist_state"),
)
PIXEL_SPEC = AgentSpec(
    {"side": (16, 16, 3), "wrist": (16, 16, 3), "proprio": (3,)}, ("proprio", "side", "wrist"), ("proprio", "wrist")
)


JOINT_OPTIONS = {f.name for f in dataclasses.fields(JointOptions)}


def tiny_config(**kw) -> AgentConfig:
    """A small AgentConfig; keyword arguments naming a joint-critic option go into its `joint` dict."""
    base = dict(
        hidden_dim=8, vector_features=4, image_features=8, batch_size=6, init_alpha_c=0.3, init_alpha_d=0.2, drq_pad=0
    )
    # the loss references were written for two members with the min over all (the defaults before config
    # version 9); tests of the screened defaults say so
    base.update(ensemble_size=2, target_subset=0)
    joint = {k: kw.pop(k) for k in list(kw) if k in JOINT_OPTIONS}
    base.update(kw)
    if joint:
        base["joint"] = {**base.get("joint", {}), **joint}
    return AgentConfig(**base)


def tiny_core(spec=STATE_SPEC, seed=0, **kw) -> AgentCore:
    torch.manual_seed(seed)
    core = AgentCore(spec, tiny_config(**kw))
    # make online and target critics differ so the test sees which one is used
    with torch.no_grad():
        for p in core.target_critics.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return core


def random_obs(spec: AgentSpec, n: int, rng: np.random.Generator) -> dict:
    out = {}
    for k, shape in spec.obs_shapes.items():
        if len(shape) == 3:
            out[k] = rng.integers(0, 256, size=(n, *shape), dtype=np.uint8)
        else:
            out[k] = rng.normal(size=(n, *shape)).astype(np.float32)
    return out


def hand_batch(spec=STATE_SPEC, n=6, seed=0) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "obs": random_obs(spec, n, rng),
        "next_obs": random_obs(spec, n, rng),
        "a_c": rng.uniform(-1, 1, (n, 6)).astype(np.float32),
        "a_d": np.array([0, 1, 2, 2, 1, 0][:n], np.int64),
        "r_task": np.array([0, 0, 1, 0, 0, 1][:n], np.float32),
        "potential": np.array([0.0, 0.5, 1.0, 0.2, 0.0, 1.0][:n], np.float32),
        "next_potential": np.array([0.3, 1.0, 0.0, 0.2, 0.0, 1.0][:n], np.float32),
        "switch_penalty": np.array([0.0, -0.02, -0.02, 0.0, 0.0, 0.0][:n], np.float32),
        "terminated": np.array([0, 0, 1, 0, 0, 1][:n], np.bool_),
        "truncated": np.array([0, 0, 0, 1, 0, 0][:n], np.bool_),
        "intervened": np.zeros(n, np.bool_),
        "from_demo": np.array([1, 1, 1, 0, 0, 0][:n], np.bool_),  # MixedSampler: the demo buffer's rows first
        # the actions the data executed at s' (row 2 and 5 end their episodes, row 3 is the buffer's newest)
        "next_a_c": rng.uniform(-1, 1, (n, 6)).astype(np.float32),
        "next_a_d": np.array([2, 1, 0, 0, 2, 1][:n], np.int64),
        "has_next": np.array([1, 1, 0, 0, 1, 0][:n], np.float32),
        "next_intervened": np.array([0, 1, 0, 0, 0, 0][:n], np.bool_),  # the operator took over after row 1
    }


def to_np(t: torch.Tensor) -> np.ndarray:
    """A tensor as float64 numpy, for the independent reference computations of the tests."""
    return t.detach().cpu().numpy().astype(np.float64)


def softmax(x: np.ndarray) -> np.ndarray:
    """Softmax over the last axis, in numpy."""
    e = np.exp(x - x.max(-1, keepdims=True))
    return e / e.sum(-1, keepdims=True)
