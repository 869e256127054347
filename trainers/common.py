"""Shared CLI plumbing: flags generated from the config dataclasses, env wiring, demo recording."""

from __future__ import annotations

import argparse
import concurrent.futures
import copy
import dataclasses
import json
import multiprocessing
import shutil
import sys
import time
from pathlib import Path

import envs
from envs.interfaces import BackendError
from harc_marl.agents.core import resolve_device
from harc_marl.agents.harc_joint import JointOptions
from harc_marl.agents.methods import (
    METHOD_TABLE,
    apply_presets,
    make_method,
    method_info,
    methods_of,
    preset_conflicts,
)
from harc_marl.cli import HelpFormatter, Parser
from harc_marl.config import (
    AgentConfig,
    EnvConfig,
    OperatorConfig,
    RunConfig,
    TrainConfig,
    parse_assignments,
    validate,
)
from harc_marl.data import checkpoint
from harc_marl.data.demos import DemoWriter, read_header
from harc_marl.hil.claims import ClaimReview, KeyConfirmer, TruthConfirmer
from harc_marl.hil.success import make_detector
from harc_marl.hil.teleop import DEVICES, DeviceUnavailable, require_device_package
from harc_marl.runtime.loop import joint_obs, transition_fields
from harc_marl.runtime.rollout import run_episode
from harc_marl.runtime.trainer import RunInterrupted, Trainer, spec_from_env

RUN_LOGS = ("metrics.jsonl", "tb", "eval.json")  # what a run writes besides its checkpoint


class AssignAction(argparse.Action):
    """`--joint NAME=VALUE`, repeatable: the assignments collected into one dict (config.parse_assignments)."""

    def __call__(self, parser, namespace, values, option_string=None):
        try:
            parsed = parse_assignments([values], option_string)
        except ValueError as err:
            parser.error(str(err))
        setattr(namespace, self.dest, {**(getattr(namespace, self.dest, None) or {}), **parsed})


def add_dataclass_flags(
    parser: argparse.ArgumentParser, cls, title: str, skip: tuple[str, ...] = (), full: bool = True
) -> None:
    """One flag per field of the config dataclass `cls`; without `full`, `advanced` fields are accepted but
    left out of --help (`--help-all` lists them)."""
    group = parser.add_argument_group(title, cls.__doc__)
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        flag = "--" + f.name.replace("_", "-")
        shown = full or not f.metadata.get("advanced")
        kw = {"help": f.metadata.get("help", "") if shown else argparse.SUPPRESS, "dest": f"{cls.__name__}.{f.name}"}
        if f.default is dataclasses.MISSING:  # a dict field: NAME=VALUE assignments
            group.add_argument(flag, action=AssignAction, default={}, metavar="NAME=VALUE", **kw)
            continue
        kw["default"] = f.default
        if "choices" in f.metadata:
            kw["choices"] = f.metadata["choices"]
        if "choices" not in f.metadata and not isinstance(f.default, bool):
            kw["metavar"] = f.name.upper()
        if isinstance(f.default, bool):
            group.add_argument(flag, action=argparse.BooleanOptionalAction, **kw)
        else:
            group.add_argument(flag, type=type(f.default), **kw)


class HelpAllAction(argparse.Action):
    """`--help-all`: the help with every flag, the advanced ones and the joint critic's options too."""

    def __init__(self, option_strings, dest, build=None, **kw):
        self.build = build
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        self.build().print_help()
        parser.exit(0)


def joint_options_help() -> str:
    lines = ["the joint critic's options (--joint NAME=VALUE; methods harc_joint, harc_joint_no_hra, harc_paper):"]
    for f in dataclasses.fields(JointOptions):
        choices = f" {{{', '.join(map(str, f.metadata['choices']))}}}" if "choices" in f.metadata else ""
        lines.append(f"  {f.name}{choices}: {f.metadata['help']} (default: {f.default})")
    return "\n".join(lines)


def as_flag_message(err: Exception) -> str:
    """A config error as the CLI user sees it: a message that starts with a field's name names its flag
    (`seed must be ...` -> `--seed must be ...`)."""
    text = str(err)
    name = text.split(" ", 1)[0]
    fields = {f.name for c in (TrainConfig, EnvConfig, AgentConfig, OperatorConfig) for f in dataclasses.fields(c)}
    return "--" + name.replace("_", "-") + text[len(name) :] if name in fields else text


def build_parser(
    prog: str, description: str, method_choices: tuple[str, ...], full: bool = False
) -> argparse.ArgumentParser:
    """The trainer's parser; `--help` lists the flags of a first run, `--help-all` (`full`) every one."""
    epilog = (
        joint_options_help() if full else "--help-all lists every flag (the tuning knobs, the joint critic's options)"
    )
    p = Parser(prog=prog, description=description, epilog=epilog, formatter_class=HelpFormatter)
    p.add_argument("--resume", action="store_true", help="continue the run in --out exactly from its checkpoint")
    p.add_argument(
        "--overwrite", action="store_true", help="start over in an --out that holds logs of a run without a checkpoint"
    )
    p.add_argument(
        "--help-all",
        action=HelpAllAction,
        build=lambda: build_parser(prog, description, method_choices, full=True),
        help="show every flag and exit",
    )
    add_dataclass_flags(p, TrainConfig, "run", full=full)
    add_dataclass_flags(p, EnvConfig, "env (its constructor arguments, DESIGN §2.2)", full=full)
    add_dataclass_flags(p, AgentConfig, "agent (Table I)", full=full)
    add_dataclass_flags(p, OperatorConfig, "operator (DESIGN §2.4)", full=full)
    for action in p._actions:
        if action.dest == "AgentConfig.method":
            action.choices = method_choices
            action.default = method_choices[0]
        field = action.dest.split(".", 1)[-1]
        presets = dict(METHOD_TABLE[method_choices[0]].presets)
        if action.dest.startswith("AgentConfig.") and field in presets:
            action.default = presets[field]  # --help shows what the CLI's own method is defined with
        if action.dest == "TrainConfig.env":
            action.choices = envs.ENV_IDS  # --help and a wrong id list them
        if action.dest == "EnvConfig.obs_mode":  # `--obs` is short for `--obs-mode`
            action.option_strings.append("--obs")
            p._option_string_actions["--obs"] = action
    return p


def config_from_args(args: argparse.Namespace) -> RunConfig:
    values: dict[str, dict] = {"TrainConfig": {}, "AgentConfig": {}, "OperatorConfig": {}, "EnvConfig": {}}
    for key, v in vars(args).items():
        if "." in key:
            cls, name = key.split(".", 1)
            values[cls][name] = v
    cfg = RunConfig(
        TrainConfig(**values["TrainConfig"]),
        AgentConfig(**values["AgentConfig"]),
        OperatorConfig(**values["OperatorConfig"]),
        EnvConfig(**values["EnvConfig"]),
    )
    cfg.agent = apply_presets(cfg.agent)  # the fields the method is defined with (an explicit other value is refused)
    return cfg


def check_demo_capacity(cfg: RunConfig) -> None:
    """The demo buffer must hold every demonstration: the file's transitions, or num_demos x max_cycles."""
    t = cfg.train
    if t.demos:
        try:
            n = int(read_header(t.demos)["transitions"])
        except (OSError, ValueError) as err:
            raise ValueError(f"--demos: {err}") from err
        what = f"the {n} transitions of --demos {t.demos}"
    else:
        n = t.num_demos * envs.registry.task_class(t.env).default_config().max_cycles
        what = f"{t.num_demos} demonstrations of up to {n // max(t.num_demos, 1)} steps"
    if t.buffer_capacity < n:
        raise ValueError(f"--buffer-capacity {t.buffer_capacity} cannot hold {what}")


def default_run_dir(cfg: RunConfig) -> Path:
    t = cfg.train
    return Path(t.out) if t.out else Path("runs") / f"{t.env}-{cfg.agent.method}-{cfg.env.obs_mode}-s{t.seed}"


# EnvConfig fields that say where r_task comes from: the trainers turn them into a success detector
REWARD_FIELDS = (
    "reward",
    "classifier",
    "confirm_window",
    "claim_frames",
    "review_rate",
    "review_by",
    "retrain_every",
    "retrain_epochs",
)


def env_kwargs(cfg: RunConfig) -> dict:
    """The env's constructor arguments of a run: its `EnvConfig` field by field, less the reward source
    (`success_detector` builds that)."""
    return {k: v for k, v in dataclasses.asdict(cfg.env).items() if k not in REWARD_FIELDS}


def success_detector(cfg: RunConfig, for_eval: bool = False):
    """r_task's source for the env (docs/design.md §6): None (the world's ground truth), the success
    classifier or the human key; evaluations in the sim judge by ground truth whatever trains."""
    e = cfg.env
    if for_eval and e.backend == "sim":
        return None
    review = None
    if e.review_rate and not for_eval:  # the training env's claims are reviewed (harc_marl/hil/claims.py)
        confirmer = TruthConfirmer() if e.review_by == "truth" else KeyConfirmer()
        review = ClaimReview(confirmer, e.review_rate, e.retrain_every, e.retrain_epochs, seed=cfg.train.seed + 7)
    return make_detector(
        e.reward, e.classifier, confirm_window=e.confirm_window, claim_frames=e.claim_frames, review=review
    )


VIDEO_RENDER_SIZE = (240, 320)  # the third-person camera of evaluation videos (--eval-video)


def make_env(cfg: RunConfig, for_eval: bool = False):
    """The run's env, with its success detector; an evaluation env renders when videos are asked for."""
    kwargs = env_kwargs(cfg)
    if for_eval and cfg.train.eval_video:
        kwargs.update(render_mode="rgb_array", render_size=VIDEO_RENDER_SIZE)
    return envs.make(cfg.train.env, success=success_detector(cfg, for_eval), **kwargs)


def record_demos(
    env_id: str,
    episodes: int,
    out: Path,
    env_options: dict | None = None,
    seed: int = 0,
    max_attempts: int | None = None,
    verbose: bool = True,
    success=None,
    progress_every: float = 5.0,
) -> Path:
    """Record `episodes` successful scripted-expert episodes into a `harc-demos` file; `env_options` are
    the env's constructor arguments (an `EnvConfig` as a dict less its reward source; default: EnvConfig's
    defaults); `success` the success detector (None: the world's ground truth). With `verbose`, a progress
    line every `progress_every` seconds (a 10 Hz robot records 20 demos in ~2 minutes)."""
    defaults = {k: v for k, v in dataclasses.asdict(EnvConfig()).items() if k not in REWARD_FIELDS}
    options = {**defaults, **(env_options or {})}
    env = envs.make(env_id, success=success, **options)
    expert = envs.make_expert(env)
    spec, obs_spec = spec_from_env(env)
    writer = DemoWriter(env_id, options, obs_spec, spec.arm_keys, spec.gripper_keys)
    max_attempts = max_attempts or 3 * episodes
    attempts = 0
    observations: list[dict] = []
    transitions: list[dict] = []

    def start(obs: dict, info: dict) -> None:
        expert.reset()
        observations.append(joint_obs(obs))

    def record(obs, action, rewards, terminated, truncated, info) -> None:
        observations.append(joint_obs(obs))
        transitions.append(transition_fields(action, info, terminated, truncated, intervened=False))

    started = said = time.monotonic()
    while len(writer.lengths) < episodes:
        if verbose and time.monotonic() - said >= progress_every:
            said = time.monotonic()
            print(f"recording demos: {len(writer.lengths)} of {episodes} ({attempts} tries, {said - started:.0f} s)")
        if attempts >= max_attempts:
            raise RuntimeError(
                f"only {len(writer.lengths)} of {episodes} expert episodes succeeded in {attempts} tries"
            )
        observations.clear()
        transitions.clear()
        episode_seed = 1_000_000 + seed * 10_000 + attempts
        attempts += 1
        info, _ = run_episode(env, lambda obs, info: expert.act(), episode_seed, on_reset=start, on_step=record)
        if info["is_success"]:
            writer.add_episode(list(observations), list(transitions))
    env.close()
    writer.save(out)
    if verbose:
        print(
            f"recorded {episodes} successful expert episodes ({sum(writer.lengths)} transitions, "
            f"{attempts} tries) -> {out}"
        )
    return Path(out)


RESUME_OVERRIDABLE = {
    "steps",
    "stop_at",
    "eval_every",
    "eval_episodes",
    "log_every",
    "checkpoint_every",
    "progress",
    "threads",
    "device",
    "out",
}


def check_resumable(run_dir: Path, prog: str) -> None:
    """--resume needs a readable checkpoint; a damaged one names the previous checkpoint to fall back to."""
    path, prev = run_dir / "checkpoint.pt", checkpoint.previous(run_dir / "checkpoint.pt")
    try:
        checkpoint.load_run_checkpoint(path)
        return
    except ValueError as err:
        problem = str(err)
    hint = f"pass --overwrite to start over in {run_dir}"
    if prev.exists():
        try:
            step = checkpoint.load_run_checkpoint(prev)["env_step"]
            hint = f"the previous checkpoint (env step {step}) is {prev}: `mv {prev} {path}` and --resume again, " + (
                f"or {hint}"
            )
        except ValueError:
            pass
    raise SystemExit(f"{prog}: error: --resume: {problem}; {hint}")


def readable_checkpoint(path: Path) -> bool:
    try:
        checkpoint.load_run_checkpoint(path)
        return True
    except ValueError:
        return False


def saved_config(run_dir: Path, prog: str) -> dict:
    """The run's config: config.json, or the copy inside its checkpoint when config.json is gone."""
    path = run_dir / "config.json"
    try:
        if path.exists():
            return json.loads(path.read_text())
        return checkpoint.load_run_checkpoint(run_dir / "checkpoint.pt")["config"]
    except (ValueError, KeyError) as err:
        raise SystemExit(f"{prog}: error: {path}: cannot read the run's config ({err})") from err


def resume_config(
    run_dir: Path, cfg: RunConfig, explicit: set[str], prog: str, method_choices: tuple[str, ...]
) -> RunConfig:
    """The run's saved config; only bookkeeping flags (--steps, logging, device) may change on resume."""
    saved = RunConfig.from_dict(saved_config(run_dir, prog))
    if saved.agent.method not in method_choices:
        module = "trainers.hilserl" if saved.agent.method == "hilserl" else "trainers.harc"
        raise SystemExit(
            f"{prog}: error: {run_dir} is a {saved.agent.method!r} run; resume it with python -m {module} --resume"
        )
    for section in ("train", "agent", "operator", "env"):
        mine, theirs = getattr(cfg, section), getattr(saved, section)
        for f in dataclasses.fields(mine):
            if f.name in explicit and getattr(mine, f.name) != getattr(theirs, f.name):
                if f.name not in RESUME_OVERRIDABLE:
                    raise SystemExit(
                        f"{prog}: error: --{f.name.replace('_', '-')} cannot change on --resume "
                        f"(the run has {getattr(theirs, f.name)!r})"
                    )
                setattr(theirs, f.name, getattr(mine, f.name))
    return saved


def train_main(prog: str, description: str, method_choices: tuple[str, ...], argv=None) -> dict:
    parser = build_parser(prog, description, method_choices)
    args = parser.parse_args(argv)
    explicit_parser = build_parser(prog, description, method_choices)
    for action in explicit_parser._actions:
        action.default = argparse.SUPPRESS
    explicit = {k.split(".", 1)[-1] for k in vars(explicit_parser.parse_args(argv))}
    given = {k.split(".", 1)[1]: v for k, v in vars(args).items() if k.startswith("AgentConfig.")}
    cfg = config_from_args(args)
    conflicts = preset_conflicts(AgentConfig(**given), explicit)
    if conflicts:
        raise SystemExit(f"{prog}: error: {'; '.join(conflicts)}: leave these flags out")
    try:
        return train(cfg, resume=args.resume, overwrite=args.overwrite, explicit=explicit, prog=prog)
    except KeyboardInterrupt:  # before training started (demo recording, setup): nothing to checkpoint yet
        print(f"{prog}: interrupted before training started; nothing was written to resume", file=sys.stderr)
        raise SystemExit(130) from None


def train(
    cfg: RunConfig,
    resume: bool = False,
    overwrite: bool = False,
    explicit: set[str] | frozenset[str] = frozenset(),
    prog: str = "harc-marl",
) -> dict:
    """Train (or, with `resume`, continue) the run `cfg` describes and return its evaluation: the library
    entry point behind `python -m trainers.harc|hilserl`. With `resume`, the run's saved config is used and
    only the bookkeeping fields named in `explicit` (steps, logging, device) may differ."""
    cfg = copy.deepcopy(cfg)
    method_choices = methods_of(METHOD_TABLE[cfg.agent.method].cli) if cfg.agent.method in METHOD_TABLE else ()
    try:  # every check before a folder is made or a demo recorded
        validate(cfg)
        make_method(cfg.agent)  # a choice the method has no place for, a bad joint option
        envs.registry.task_class(cfg.train.env)
        options = env_kwargs(cfg)
        envs.check_options(**{**options, "cameras": envs.registry.parse_cameras(options["cameras"])})
        resolve_device(cfg.train.device)
        check_demo_capacity(cfg)
        if cfg.train.operator in DEVICES:
            require_device_package(cfg.train.operator)
    except (ValueError, DeviceUnavailable) as err:
        where = f"--operator {cfg.train.operator}: " if isinstance(err, DeviceUnavailable) else ""
        raise SystemExit(f"{prog}: error: {where}{as_flag_message(err)}") from err
    run_dir = default_run_dir(cfg)
    cfg.train.out = str(run_dir)
    if resume:
        check_resumable(run_dir, prog)
    if not resume and (run_dir / "checkpoint.pt").exists():
        if not (overwrite and not readable_checkpoint(run_dir / "checkpoint.pt")):
            raise SystemExit(f"{prog}: error: {run_dir} already holds a run; pass --resume or another --out")
        for name in ("checkpoint.pt", "checkpoint.prev.pt"):  # a damaged run, started over on request
            (run_dir / name).unlink(missing_ok=True)
    earlier = [n for n in RUN_LOGS if (run_dir / n).exists()]
    if not resume and earlier:
        if not overwrite:
            raise SystemExit(
                f"{prog}: error: {run_dir} holds logs of an earlier run without a checkpoint ({', '.join(earlier)}); "
                "pass --overwrite to start over, or another --out"
            )
        for name in earlier:
            shutil.rmtree(run_dir / name) if (run_dir / name).is_dir() else (run_dir / name).unlink()
    if resume:
        cfg = resume_config(run_dir, cfg, set(explicit), prog, method_choices)
        cfg.train.out = str(run_dir)
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:  # an existing file, a read-only or virtual file system
        raise SystemExit(f"{prog}: error: --out {run_dir}: cannot make the run folder ({err.strerror})") from err
    demo_path = Path(cfg.train.demos) if cfg.train.demos else run_dir / "demos.npz"
    if not resume and cfg.train.demos:
        try:
            read_header(demo_path)
        except (OSError, ValueError) as err:
            raise SystemExit(f"{prog}: error: --demos: {err}") from err
    use_demos = None if resume or (not cfg.train.demos and cfg.train.num_demos == 0) else demo_path
    trainer = None
    try:
        if not resume and not cfg.train.demos and not demo_path.exists() and cfg.train.num_demos > 0:
            record_demos(
                cfg.train.env,
                cfg.train.num_demos,
                demo_path,
                env_kwargs(cfg),
                seed=cfg.train.seed,
                success=success_detector(cfg),
            )
        trainer = Trainer(
            cfg,
            run_dir,
            make_env=lambda: make_env(cfg),
            make_eval_env=lambda: make_env(cfg, for_eval=True),
            make_expert=envs.make_expert,
            demo_path=use_demos,
            resume=resume,
        )
        result = trainer.run()
    except KeyboardInterrupt:  # a second Ctrl-C: stopped at once, mid-step; the last checkpoint stands
        started = trainer is not None and trainer.env_step > 0
        if started and not (run_dir / "checkpoint.pt").exists():
            print(
                f"{prog}: stopped at once (second signal) at env step {trainer.env_step}, before the first "
                f"checkpoint (every {cfg.train.checkpoint_every} steps): nothing to resume from; start over "
                "with --overwrite",
                file=sys.stderr,
            )
            raise SystemExit(130) from None
        if (run_dir / "checkpoint.pt").exists():
            step = checkpoint.load_run_checkpoint(run_dir / "checkpoint.pt")["env_step"]
            print(
                f"{prog}: stopped at once (second signal); the checkpoint of env step {step} stands. "
                f"Resume with: {resume_command(cfg, run_dir)}",
                file=sys.stderr,
            )
            raise SystemExit(130) from None
        raise
    except RunInterrupted as stop:
        print(
            f"{prog}: interrupted (signal {stop.signum}) after env step {stop.step}; checkpoint written. "
            f"Resume with: {resume_command(cfg, run_dir)}",
            file=sys.stderr,
        )
        raise
    except ValueError as err:
        raise SystemExit(f"{prog}: error: {err}") from err
    except DeviceUnavailable as err:  # a teleop device or the success key's listener is missing
        text = str(err)
        if text.startswith("reward='human'"):
            text = f"--reward human: {text}"
        elif not text.startswith("--"):  # the claims' key names its flag itself (`--review-by key ...`)
            text = f"--operator {cfg.train.operator}: {text}"
        raise SystemExit(f"{prog}: {text}") from err
    except BackendError as err:  # the robot server or a camera failed or cannot be reached
        raise SystemExit(f"{prog}: error: {err}") from err
    print(
        f"eval success {result['success_rate']:.2f} (deterministic arm {result['success_rate_deterministic_arm']:.2f})"
        f" after {result['env_steps']} env steps -> {run_dir}",
        file=sys.stderr,
    )
    return result


def resume_command(cfg: RunConfig, run_dir: Path) -> str:
    """The command that continues a run: its method's trainer under this interpreter."""
    return f"{sys.executable} -m trainers.{method_info(cfg.agent.method).cli} --resume --out {run_dir}"


def train_or_resume(cfg: RunConfig) -> dict:
    """Train the run `cfg` names, or continue it from its checkpoint; a run killed before its first
    checkpoint starts over (the comparison's unit of work, importable by its worker processes)."""
    run_dir = Path(cfg.train.out)
    resume = (run_dir / "checkpoint.pt").exists()
    overwrite = run_dir.exists() and not resume
    return train(cfg, resume, overwrite, explicit={"steps", "out", "progress"}, prog=f"train[{cfg.agent.method}]")


def run_config(
    base: RunConfig, task: str, method: str, seed: int, run_dir: Path, demos: Path, budget: dict
) -> RunConfig:
    """One (task, method, seed) run of a comparison: `base` (the trainer arguments' config) with this run's
    fields and the comparison's budget (`obs`, `image_size`, `eval_episodes`, `eval_every`, `threads`,
    `steps`) set, and the method's presets applied."""
    cfg = copy.deepcopy(base)
    cfg.agent = apply_presets(dataclasses.replace(cfg.agent, method=method))
    t = cfg.train
    t.env, t.seed, t.demos, t.out, t.progress = task, seed, str(demos), str(run_dir), False
    cfg.env.obs_mode, cfg.env.image_size = budget["obs"], budget["image_size"]
    t.eval_episodes, t.eval_every, t.threads, t.steps = (
        budget["eval_episodes"],
        budget["eval_every"],
        budget["threads"],
        budget["steps"],
    )
    return cfg


def train_all(jobs: list[RunConfig], workers: int) -> None:
    """Train or resume every run: in this process one after another, or `workers` at once in separate
    processes (each run is seeded and single-threaded, so the results are the same)."""
    if workers <= 1:
        for cfg in jobs:
            train_or_resume(cfg)
        return
    context = multiprocessing.get_context("spawn")  # no forked torch / GL state
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = {pool.submit(train_or_resume, cfg): cfg.train.out for cfg in jobs}
        failed = []
        for future in concurrent.futures.as_completed(futures):
            try:
                future.result()
            except (Exception, SystemExit) as err:  # finish the other runs, then report
                failed.append(f"{futures[future]}: {err!r}")
    if failed:
        raise RuntimeError("runs failed (rerun to resume the others):\n" + "\n".join(failed))


def check_settings(out: Path, settings: dict) -> None:
    """Record the settings of the runs under `out`; a folder holding runs made with other settings is
    refused (ValueError naming them), so one table never mixes runs made differently."""
    path = out / "settings.json"
    if path.exists():
        old = json.loads(path.read_text())
        changed = sorted(k for k in set(old) | set(settings) if old.get(k) != settings.get(k))
        if changed:
            raise ValueError(f"{out} holds runs made with other settings ({', '.join(changed)}); use another --out")
    else:
        out.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(settings, indent=2))
