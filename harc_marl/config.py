"""Dataclass configs with the Table I defaults (DESIGN §3.4) and every open choice as a named flag.

Each field carries a one-line `help`; the trainers' CLI flags and `--help` are generated from them.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any


def _f(default: Any, help: str, choices: tuple | None = None, limits: str = "", advanced: bool = False):  # noqa: A002
    """A config field: its `help` line, its `choices`, and its `limits` as an interval, e.g. "[0, 1]", "(0, inf)"
    or "[1, inf)" (brackets closed, parentheses open); `validate` checks both for every field. An `advanced`
    field's flag is listed by `--help-all` only (tuning knobs a first run never needs)."""
    meta = {"help": help, "advanced": advanced}
    if choices is not None:
        meta["choices"] = choices
    if limits:
        meta["limits"] = _interval(limits)
    return field(default=default, metadata=meta)


option_field = _f  # the same field spec for option dataclasses outside this module (agents/harc_joint.py)


def _interval(text: str) -> tuple[float, float, bool, bool]:
    """ "[0, 1)" -> (0, 1, True, False): low, high, and whether each end is included."""
    lo, hi = (float(v) for v in text[1:-1].split(","))
    return lo, hi, text[0] == "[", text[-1] == "]"


def _within(value: float, limits: tuple[float, float, bool, bool]) -> bool:
    lo, hi, lo_in, hi_in = limits
    return (lo <= value if lo_in else lo < value) and (value <= hi if hi_in else value < hi)


def _interval_text(limits: tuple[float, float, bool, bool]) -> str:
    """(0, inf, True, False) -> ">= 0"; (0, 1, True, True) -> "in [0, 1]"."""
    lo, hi, lo_in, hi_in = limits
    num = lambda v: "2**32" if v == 2**32 else f"{v:g}"  # noqa: E731
    if hi == float("inf"):
        return f"{'>=' if lo_in else '>'} {num(lo)}"
    return f"in {'[' if lo_in else '('}{num(lo)}, {num(hi)}{']' if hi_in else ')'}"


# The methods by name (the table of their loss classes, labels and presets is harc_marl.agents.methods)
METHODS = (
    "harc",
    "hilserl",
    "harc_no_hra",
    "harc_no_grasp",
    "harc_layernorm",
    "harc_joint",
    "harc_joint_no_hra",
    "harc_paper",
)


def critic_norm(agent: AgentConfig) -> str:
    """The normalization of the critics' MLPs: `critic_norm`, or `norm` where it says `same`."""
    return agent.norm if agent.critic_norm == "same" else agent.critic_norm


@dataclass
class AgentConfig:
    """Networks, losses and the update schedule (DESIGN §3.1-3.4, Table I)."""

    method: str = _f("harc", "which losses: HARC or a baseline/ablation", METHODS)
    gamma: float = _f(0.97, "discount", limits="(0, 1)")
    ensemble_size: int = _f(4, "critic ensemble members E per head (2 before config version 9)", limits="[1, inf)")
    diagnostics_every: int = _f(
        50, "critic steps between the learner's diagnostics (0: never; DESIGN §5)", limits="[0, inf)", advanced=True
    )
    target_subset: int = _f(
        2,
        "the critic target's min over this many members drawn at random each critic step (REDQ; 0: all E)",
        limits="[0, inf)",
    )
    hidden_dim: int = _f(256, "width of the two hidden layers of critic, heads and actors", limits="[1, inf)")
    image_encoder: str = _f("small_cnn", "image encoder", ("small_cnn", "resnet10"))
    image_features: int = _f(256, "image encoder output size", limits="[1, inf)", advanced=True)
    vector_features: int = _f(64, "proprio / privileged-state encoder output size", limits="[1, inf)", advanced=True)
    norm: str = _f("rms", "normalization in encoders and MLPs", ("rms", "layer"))
    critic_norm: str = _f(
        "same", "normalization in the critics' MLPs (same: as norm)", ("same", "rms", "layer", "none")
    )
    batch_size: int = _f(256, "transitions per critic step", limits="[1, inf)")
    demo_fraction: float = _f(0.5, "share of each batch drawn from the demo buffer (RLPD 50/50)", limits="[0, 1]")
    utd: int = _f(2, "critic steps per learner iteration (update-to-data ratio)", limits="[1, inf)")
    actor_update_every: int = _f(
        4, "actors and temperatures update every N-th critic step (2 = HIL-SERL)", limits="[1, inf)"
    )
    tau: float = _f(0.005, "Polyak rate of the target critic, after every critic step", limits="(0, 1]", advanced=True)
    critic_lr: float = _f(3e-4, "Adam learning rate of critic and encoder", limits="(0, inf)", advanced=True)
    actor_lr: float = _f(3e-4, "Adam learning rate of the arm actor", limits="(0, inf)", advanced=True)
    gripper_lr: float = _f(3e-4, "Adam learning rate of the gripper actor", limits="(0, inf)", advanced=True)
    temperature_lr: float = _f(3e-4, "Adam learning rate of both temperatures", limits="(0, inf)", advanced=True)
    init_alpha_c: float = _f(0.01, "initial arm temperature alpha_c", limits="(0, inf)", advanced=True)
    init_alpha_d: float = _f(0.01, "initial gripper temperature alpha_d", limits="(0, inf)", advanced=True)
    target_entropy_c: float = _f(-3.0, "arm target entropy Hbar_c (nats)", advanced=True)
    target_entropy_d: float = _f(0.1, "gripper target entropy Hbar_d (nats; max ln 3)", advanced=True)
    grasp_value_coef: float = _f(0.0, "lambda_g: weight of the grasp head in the gripper's Q_mix (paper: 1)")
    arm_grasp_value_coef: float = _f(0.0, "lambda_g in the arm's Q_mix (paper: 1; DESIGN §3.3)")
    gripper_switch_penalty: str = _f(
        "grasp",
        "the head of the gripper's own critic whose target carries the switch penalty P: grasp (in r_grasp, "
        "DESIGN §2.3; at lambda_g 0 the gripper's objective never sees it) or task (a flip costs the gripper, as in "
        "HIL-SERL's grasp DQN; the grasp head then learns the shaping term alone)",
        ("grasp", "task"),
        advanced=True,
    )
    joint: dict = field(
        default_factory=dict,
        metadata={
            "help": "the joint critic's own options as NAME=VALUE (harc_joint*, harc_paper; docs/design.md §3.3)"
        },
    )
    critic_trunk: str = _f(
        "separate", "each head its own MLP, or all heads of a member on one trunk (the paper)", ("separate", "shared")
    )
    gripper_update_every: int = _f(
        0, "gripper actor and alpha_d update every N-th critic step (0: with the arm)", limits="[0, inf)", advanced=True
    )
    gripper_collect: str = _f(
        "sample", "the gripper samples or acts greedily while collecting data", ("sample", "greedy"), advanced=True
    )
    gripper_joint_obs: bool = _f(
        False, "the gripper actor reads both agents' observations (HIL-SERL's always does)", advanced=True
    )
    grasp_reward_coef: float = _f(1.0, "c_g: r_grasp = c_g (gamma Phi' - Phi) + P", advanced=True)
    actor_ensemble_agg: str = _f("mean", "how actors aggregate the ensemble", ("mean", "min"), advanced=True)
    terminal_potential_zero: bool = _f(False, "treat Phi(s') as 0 on terminal transitions", advanced=True)
    intervention_penalty: float = _f(
        0.0,
        "subtracted from r_task of the policy's last step before an operator takeover (RLIF; 0: none)",
        limits="[0, inf)",
    )
    arm_bc_coef: float = _f(
        0.0,
        "beta: the arm actor's loss adds beta x the mean squared gap of its mean action to the expert's on the "
        "batch's demo-buffer and intervention rows (TD3+BC, ConRFT; 0: none)",
        limits="[0, inf)",
    )
    bootstrap_truncation: bool = _f(True, "bootstrap through time-limit truncation (False: HIL-SERL)", advanced=True)
    log_std_min: float = _f(-11.5129, "arm actor log-std lower clip (std 1e-5)", advanced=True)
    log_std_max: float = _f(1.6094, "arm actor log-std upper clip (std 5)", advanced=True)
    drq_pad: int = _f(4, "DrQ random-shift padding in pixels (0 disables)", limits="[0, inf)", advanced=True)
    fused_adam: bool = _f(True, "fused Adam kernels (the same update rule in one kernel per step)", advanced=True)
    compile: bool = _f(
        False,
        "torch.compile the critic and actor MLPs: the same losses; HARC's learner 1.22x, HIL-SERL's 1.0x on one "
        "CPU core, after ~1 min of compilation (benchmarks/learner_throughput.py --compile)",
        advanced=True,
    )
    bf16_autocast: bool = _f(
        False,
        "bfloat16 autocast + channels-last for the conv encoders (fast on AMX CPUs, GPUs; ~7x slower on a CPU "
        "without a bf16 kernel)",
        advanced=True,
    )
    critic_matmul: str = _f(
        "float32",
        "dtype of the critics' hidden-layer matmuls: bfloat16 rounds their inputs, keeps float32 products",
        ("float32", "bfloat16"),
    )


@dataclass
class OperatorConfig:
    """The scripted operator's stuck rule (DESIGN §2.4)."""

    patience: int = _f(
        0, "take over when progress has not improved for this many steps (0: the task's default)", limits="[0, inf)"
    )
    takeover: int = _f(
        0, "most steps one takeover lasts; exact length with --release steps (0: the task's default)", limits="[0, inf)"
    )
    release: str = _f(
        "stage", "hand back at the next new stage (stage) or after takeover steps (steps)", ("stage", "steps")
    )
    min_improvement: float = _f(0.01, "progress must rise by this much to count as an improvement", advanced=True)
    loss_patience: int = _f(
        0,
        "release=stage: take over once the stage has stayed below its best for this many steps (0: the task's default)",
        limits="[0, inf)",
    )
    budget: int = _f(-1, "max intervened steps per episode (-1: unlimited)", limits="[-1, inf)")
    deadline: int = _f(
        -1,
        "take over for the rest of an episode once at most this many steps remain (0: never, -1: the task's default)",
        limits="[-1, inf)",
    )
    success_floor: float = _f(
        0.0,
        "while fewer of the last 20 episodes succeeded than this share, wait only floor_patience steps",
        limits="[0, 1]",
    )
    floor_patience: int = _f(0, "the stuck patience below success_floor (0: the task's patience)", limits="[0, inf)")
    floor_deadline: int = _f(
        0, "the deadline below success_floor (0: the deadline as set above it too)", limits="[0, inf)", advanced=True
    )
    guard_release: bool = _f(
        False,
        "keep the gripper closed when the policy opens it on a held object off its goal (a gripper-only intervention)",
    )


@dataclass
class TrainConfig:
    """A training run: env, budget, data, logging (DESIGN §3.5, §5)."""

    env: str = _f("tennis_ball_pnp_v0", "env id")
    steps: int = _f(30000, "env steps of training", limits="[0, inf)")
    seed: int = _f(0, "seed of env, networks, sampling", limits="[0, 4294967296)")
    device: str = _f("auto", "torch device", ("auto", "cpu", "cuda"))
    operator: str = _f(
        "scripted",
        "intervention source (teleop devices: DESIGN §6)",
        ("scripted", "none", "keyboard", "gamepad", "spacemouse"),
    )
    out: str = _f("", "run directory (default runs/<env>-<method>-<obs_mode>-s<seed>)")
    demos: str = _f("", "demo file; empty: record num_demos expert episodes into the run directory")
    num_demos: int = _f(20, "expert demonstrations to record when no demo file is given", limits="[0, inf)")
    buffer_capacity: int = _f(100_000, "transitions per buffer (demo and policy)", limits="[1, inf)", advanced=True)
    training_starts: int = _f(100, "env steps before the first learner iteration", limits="[0, inf)", advanced=True)
    sync_every: int = _f(10, "learner iterations between weight syncs to the actor", limits="[1, inf)", advanced=True)
    log_every: int = _f(1000, "env steps between learner-metric log lines (0: none)", limits="[0, inf)")
    eval_every: int = _f(5000, "env steps between evaluations (0: only at the end)", limits="[0, inf)")
    eval_episodes: int = _f(20, "episodes per evaluation (no interventions)", limits="[1, inf)")
    stop_at: float = _f(
        0.0,
        "stop once two evaluations in a row reach this success rate (0: never; the run's headline is then the step)",
        limits="[0, 1]",
    )
    eval_video: int = _f(
        0,
        "the first N episodes of each evaluation as mp4 (render camera beside wrist) in videos/ and TensorBoard",
        limits="[0, inf)",
    )
    checkpoint_every: int = _f(
        5000, "env steps between checkpoints (0: only at the end)", limits="[0, inf)", advanced=True
    )
    threads: int = _f(
        1,
        "torch CPU threads (0: torch's default, which slows down sharply when other processes are busy)",
        limits="[0, inf)",
    )
    progress: bool = _f(True, "show a progress bar")
    # DESIGN §9: several actors on Ray (0: one actor in this process, the deterministic default)
    actors: int = _f(0, "actor processes on Ray (0: the in-process actor); needs harc-marl[ray]", limits="[0, inf)")
    ray_address: str = _f("", "Ray cluster to join (auto, HOST:PORT); empty: start Ray in this process", advanced=True)
    actor_resources: str = _f("", "Ray resources per actor as JSON, e.g. '{\"sim\": 1}'", advanced=True)
    actor_chunk: int = _f(
        20,
        "env steps per message from an actor to the learner (fewer at episode ends)",
        limits="[1, inf)",
        advanced=True,
    )
    actor_deadline: float = _f(
        30.0,
        "seconds without a poll answer or an env step before an actor is replaced",
        limits="(0, inf)",
        advanced=True,
    )
    actor_rate: float = _f(
        0.0,
        "env steps per second per actor (0: as fast as it can; 10: a 10 Hz robot)",
        limits="[0, inf)",
        advanced=True,
    )


@dataclass
class EnvConfig:
    """The env's own constructor arguments (DESIGN §2.2), by their names: `envs.make(id, **asdict(env))`.
    Stored whole in run configs and demo headers."""

    obs_mode: str = _f("state", "observation mode", ("state", "pixels"))
    image_size: int = _f(64, "camera size in pixels mode")
    gripper_command_in_proprio: bool = _f(True, "the commanded gripper state in proprio (DESIGN §2.2)", advanced=True)
    proprio_noise_std: float = _f(0.0, "Gaussian noise (std) on the measured proprio entries", advanced=True)
    state_noise_std: float = _f(0.0, "Gaussian noise (std) on the privileged state features", advanced=True)
    image_noise_std: float = _f(0.0, "Gaussian pixel noise (std, in 0-255 units)", advanced=True)
    visual_randomization: bool = _f(False, "randomize lighting, colours and camera poses per episode")
    success_steps: int = _f(1, "success counts once the task's test has held this many steps in a row (demos too)")
    # DESIGN §6: the backend, and where r_task comes from
    backend: str = _f("sim", "sim: MuJoCo in this process; real: a robot server (--robot-url)", ("sim", "real"))
    robot_url: str = _f("", "the robot server (backend real), e.g. http://127.0.0.1:8765; token: $HARC_ROBOT_TOKEN")
    cameras: str = _f("", "backend real: 'server' (its streams) or JSON {key: device index, file or URL}")
    reward: str = _f(
        "sim", "r_task from ground truth, the success classifier or a human key", ("sim", "classifier", "human")
    )
    classifier: str = _f("", "success classifier checkpoint (reward classifier; python -m trainers.train_classifier)")
    confirm_window: int = _f(
        20,
        "reward classifier: a success also needs the gripper's own grasp reading positive within this many steps "
        "before (0: the picture alone)",
        limits="[0, inf)",
    )
    claim_frames: int = _f(
        10,
        "reward classifier: positive frames in a row (gripper open) that make a success claim; a ball still "
        "rolling onto the goal passes a short streak (classifier_gaming.py --claim-lengths; 3 before version 7)",
        limits="[1, inf)",
    )
    # docs/design.md §6: hard negatives from training itself (harc_marl/hil/claims.py)
    review_rate: float = _f(
        0.0,
        "reward classifier: share of its claimed successes shown to a confirmer; false ones retrain it (0: off)",
        limits="[0, 1]",
    )
    review_by: str = _f(
        "truth",
        "who labels the claims shown: the sim's ground truth, or a person's y / n key (a real robot)",
        ("truth", "key"),
        advanced=True,
    )
    retrain_every: int = _f(
        20, "retrain the classifier after this many newly labelled claims (--review-rate)", limits="[1, inf)"
    )
    retrain_epochs: int = _f(
        2, "epochs of each retrain (fine-tuning from its weights)", limits="[1, inf)", advanced=True
    )


# What config.json's `version` means: 1 (no field) the first layouts; 2 adds `version` itself; 3 drops the
# agent's `critic` field (the method names its critic: harc_joint, harc_joint_no_hra); 4 moves the joint
# critic's own choices from agent fields into `agent.joint` (agents/harc_joint.py `JointOptions`); 5 adds the
# classifier's `confirm_window` (older runs ran without it: 0); 6 makes the operator's `loss_patience` a
# task default (0; every older run that had the field wrote its number, the rule before it used 3); 7 makes
# the classifier's `claim_frames` 10 (older classifier runs claimed after 3; the field means nothing without
# the classifier reward, where older files' 3 is dropped); 8 makes the operator's `deadline` a task default
# (-1; block's 100): older runs wrote their 0 (never), which keeps its meaning; 9 makes the screened critics
# the default (four per head with the target's min over two; older runs ran two with the min over all:
# `_V8_AGENT_DEFAULTS`).
CONFIG_VERSION = 9

# The agent fields version 9 changed the defaults of, with the values older runs had
_V8_AGENT_DEFAULTS = {"ensemble_size": 2, "target_subset": 0}

# The agent fields version 4 moved into `agent.joint`, with the defaults they had (a value equal to its
# default is dropped: the joint dict holds only what differs).
_V3_JOINT_FIELDS = {
    "grasp_head": "direct",
    "arm_objective": "expected",
    "critic_gripper_input": "outputs",
    "next_gripper_value": "expected",
    "gripper_entropy_backup": True,
    "gripper_objective": "sampled",
    "entropy_backup": False,
    "grasp_head_input": "all",
}

# Version 1 kept env options in `train` under other names (before EnvConfig existed).
_V1_ENV_FIELDS = {"obs": "obs_mode", "image_size": "image_size", "gripper_command_obs": "gripper_command_in_proprio"}
_V1_ENV_FIELDS.update({k: k for k in ("proprio_noise_std", "state_noise_std")})


# Methods renamed by version 3, which dropped the `critic` field (the critic is the method's own):
# (method, critic) -> method
_V2_METHODS = {
    ("harc_independent", "agents"): "harc",
    ("harc", "joint"): "harc_joint",
    ("harc_no_hra", "joint"): "harc_joint_no_hra",
    ("harc_layernorm", "joint"): "harc_joint",  # its LayerNorm stays in the config's `norm`
}


def _migrate_agent(agent: dict) -> dict:
    """A version-1 or -2 agent section as the current fields: a field it lacks gets the value it had then.

    Before `critic` existed (version 1, first layout) `grasp_value_coef` was 1.0 by default and weighed
    both actors (no `arm_grasp_value_coef` yet), and HARC's losses were the joint critic's unless the
    method was the per-agent one; HIL-SERL and the one-head ablations never read the grasp weights, which
    return to their defaults."""
    agent = dict(agent)
    method = agent.get("method", "harc")
    if "critic" not in agent:
        agent.setdefault("grasp_value_coef", 1.0)
        agent.setdefault("arm_grasp_value_coef", agent["grasp_value_coef"])
    critic = agent.pop("critic", "agents" if method == "harc_independent" else "joint")
    if method == "harc_independent":
        critic = "agents"
    agent["method"] = _V2_METHODS.get((method, critic), method)
    if agent["method"] in ("hilserl", "harc_no_hra", "harc_joint_no_hra"):  # no grasp head to weigh
        defaults = AgentConfig()
        agent["grasp_value_coef"], agent["arm_grasp_value_coef"] = (
            defaults.grasp_value_coef,
            defaults.arm_grasp_value_coef,
        )
    return agent


@dataclass
class RunConfig:
    train: TrainConfig = field(default_factory=TrainConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    operator: OperatorConfig = field(default_factory=OperatorConfig)
    env: EnvConfig = field(default_factory=EnvConfig)

    def to_dict(self) -> dict:
        return {"version": CONFIG_VERSION, **dataclasses.asdict(self)}

    @classmethod
    def from_dict(cls, d: dict) -> RunConfig:
        """A config.json of any version (a run folder or checkpoint written by an older release)."""
        version = int(d.get("version", 1))
        if version > CONFIG_VERSION:
            raise ValueError(f"config version {version} is newer than this release's ({CONFIG_VERSION}): upgrade")
        train, env, agent = dict(d["train"]), dict(d.get("env", {})), dict(d["agent"])
        if "env" not in d:  # a version-1 config written before EnvConfig existed
            env = {new: train.pop(old) for old, new in _V1_ENV_FIELDS.items() if old in train}
            env.setdefault("gripper_command_in_proprio", False)  # the first version's default
        if version < 3:
            agent = _migrate_agent(agent)
        if version < 5:
            env.setdefault("confirm_window", 0)
        if version < 7:  # the 3-frame claim every older classifier run made; meaningless for the others
            if env.get("reward", "sim") == "classifier":
                env.setdefault("claim_frames", 3)
            else:
                env.pop("claim_frames", None)
        operator = dict(d["operator"])
        if version < 6:
            operator.setdefault("loss_patience", 3)
        if version < 8:  # the deadline became a task default (-1); older runs' 0 meant never, as it still does
            operator.setdefault("deadline", 0)
        if version < 9:
            for k, v in _V8_AGENT_DEFAULTS.items():
                agent.setdefault(k, v)
        if version < 4:
            moved = {k: agent.pop(k) for k in _V3_JOINT_FIELDS if k in agent}
            agent["joint"] = {k: v for k, v in moved.items() if v != _V3_JOINT_FIELDS[k]}
        return cls(
            train=TrainConfig(**train),
            agent=AgentConfig(**agent),
            operator=OperatorConfig(**operator),
            env=EnvConfig(**env),
        )


def parse_assignments(items: list[str] | tuple[str, ...], flag: str) -> dict[str, Any]:
    """`["grasp_head=residual", "entropy_backup=true"]` -> {"grasp_head": "residual", "entropy_backup": True}:
    the values of a `--joint NAME=VALUE` flag (true / false are bools, numbers are numbers, the rest text)."""
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise ValueError(f"{flag} takes NAME=VALUE, got {item!r}")
        value: Any = text
        if text.lower() in ("true", "false"):
            value = text.lower() == "true"
        else:
            try:
                value = json.loads(text) if text[:1].isdigit() or text[:1] in "-." else text
            except json.JSONDecodeError:
                value = text
        out[name.replace("-", "_")] = value
    return out


def parse_resources(text: str) -> dict[str, float]:
    """`--actor-resources '{"sim": 1}'` -> {"sim": 1.0}; a clear error for anything else."""
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"actor_resources must be a JSON object like '{{\"sim\": 1}}', got {text!r}") from err
    if not isinstance(value, dict) or not all(
        isinstance(k, str) and isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0
        for k, v in value.items()
    ):
        raise ValueError(f"actor_resources must map resource names to positive numbers, got {text!r}")
    return {k: float(v) for k, v in value.items()}


def validate(cfg: RunConfig) -> None:
    """Raise ValueError naming the first bad field."""
    for section in (cfg.train, cfg.agent, cfg.operator, cfg.env):
        for f in dataclasses.fields(section):
            value = getattr(section, f.name)
            choices = f.metadata.get("choices")
            if choices is not None and value not in choices:
                raise ValueError(f"{f.name} must be one of {choices}, got {value!r}")
            if isinstance(f.default, bool) and not isinstance(value, bool):
                raise ValueError(f"{f.name} must be a bool, got {value!r}")
            if isinstance(f.default, (int, float)) and not isinstance(f.default, bool):
                if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
                    raise ValueError(f"{f.name} must be a number, got {value!r}")
                if isinstance(f.default, int) and not isinstance(value, int):
                    raise ValueError(f"{f.name} must be an int, got {value!r}")
            limits = f.metadata.get("limits")
            if limits is not None and not _within(value, limits):
                raise ValueError(f"{f.name} must be {_interval_text(limits)}, got {value!r}")
    joint = cfg.agent.joint
    if not isinstance(joint, dict) or not all(isinstance(k, str) for k in joint):
        raise ValueError(f"joint must be a dict of option names to values, got {joint!r}")
    # the rules between fields
    a, t, e = cfg.agent, cfg.train, cfg.env
    if t.actor_resources:
        parse_resources(t.actor_resources)
    if (t.ray_address or t.actor_resources) and not t.actors:
        raise ValueError("ray_address and actor_resources need actors >= 1 (--actors N)")
    if e.backend == "real":  # DESIGN §6: one robot server is one robot (the env's own options: envs.check_options)
        if t.actors > 1:
            raise ValueError(
                f"actors {t.actors} with backend real: every actor would drive the one robot at {e.robot_url}; "
                "use --actors 1 (its own process next to the robot) or 0"
            )
        if t.actors == 1 and t.eval_every:
            raise ValueError(
                "backend real with --actors 1: an evaluation during training would move the robot the actor "
                "is driving; use --eval-every 0 (the final evaluation runs after the actor stopped)"
            )
    if (e.reward == "classifier") != bool(e.classifier):
        raise ValueError(
            "reward classifier and classifier=<checkpoint> go together (--reward classifier --classifier P)"
        )
    if e.review_rate and e.reward != "classifier":
        raise ValueError("review_rate reviews the success classifier's claims: it needs --reward classifier")
    if e.claim_frames != EnvConfig.claim_frames and e.reward != "classifier":
        raise ValueError("claim_frames counts the success classifier's frames: it needs --reward classifier")
    if e.review_rate and t.actors:
        raise ValueError(
            "review_rate with --actors: the claims are made in the actor processes and the classifier is "
            "retrained in this one; use the in-process actor (--actors 0)"
        )
    o = cfg.operator
    scheduled = [
        n
        for n, on in (
            ("deadline", o.deadline > 0),
            ("success_floor", o.success_floor),
            ("guard_release", o.guard_release),
        )
        if on
    ]
    below_floor = [n for n in ("floor_patience", "floor_deadline") if getattr(o, n)]
    if below_floor and not o.success_floor:
        raise ValueError(f"{', '.join(below_floor)} apply below success_floor: set --success-floor F > 0")
    if scheduled and t.operator != "scripted":
        raise ValueError(
            f"{', '.join(scheduled)}: the scripted operator's schedule and guard; operator {t.operator!r} has none "
            "(use --operator scripted)"
        )
    if a.intervention_penalty and t.operator == "none":
        raise ValueError("intervention_penalty falls on the steps before operator takeovers: --operator none has none")
    if a.target_subset > a.ensemble_size:
        raise ValueError(f"target_subset must be in [0, ensemble_size={a.ensemble_size}], got {a.target_subset}")
    if a.log_std_min >= a.log_std_max:
        raise ValueError("log_std_min must be below log_std_max")
