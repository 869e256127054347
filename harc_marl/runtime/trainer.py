"""A training run end to end: buffers, demos, agent, actor/learner loop, logging, evaluation, checkpoints.

Env-agnostic: the caller passes factories for the training env, the evaluation env and the operator
(DESIGN §1: harc_marl never imports envs). Default schedule (DESIGN §3.5): one actor step, then one
learner iteration once `training_starts` steps are collected, deterministically for a given seed.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from harc_marl.agents.base import CLOSE, STAY
from harc_marl.agents.core import AgentCore, AgentSpec, NonFiniteLossError, resolve_device, to_torch
from harc_marl.agents.policy import Policy
from harc_marl.config import RunConfig, validate
from harc_marl.data import checkpoint
from harc_marl.data.demos import load_demos
from harc_marl.data.replay import MixedSampler, ReplayBuffer
from harc_marl.data.safe_io import write_json_atomic
from harc_marl.hil.operator import make_operator, task_defaults_for, with_task_defaults
from harc_marl.runtime.collectors import InProcessCollector, RayCollector
from harc_marl.runtime.distributed import ActorFailedError, RayNodeDiedError
from harc_marl.runtime.loop import ActorWorker, InProcessTransport, Learner
from harc_marl.runtime.metrics import MetricMeans, MetricsLogger, RunningAverage, expert_episodes, truncate_jsonl
from harc_marl.runtime.outcomes import FAILURES, OUTCOMES, EpisodeTrace, episode_outcome
from harc_marl.runtime.provenance import record_start
from harc_marl.runtime.rollout import run_episode

CKPT = "checkpoint.pt"


def buffer_files(env_step: int) -> dict[str, str]:
    """Buffers are saved under step-tagged names that the checkpoint records, so a crash between
    the writes never pairs a checkpoint with buffers of another step."""
    return {"demo": f"demo_buffer_{env_step:09d}.npz", "policy": f"policy_buffer_{env_step:09d}.npz"}


def spec_from_env(env) -> tuple[AgentSpec, dict]:
    """Agent keys and shapes from the env's per-agent Dict spaces; the replay obs spec (shape, dtype)."""
    arm, grip = env.observation_space("arm"), env.observation_space("gripper")
    obs_spec = {}
    for space in (arm, grip):
        for k, s in space.spaces.items():
            obs_spec[k] = (tuple(s.shape), np.dtype(s.dtype))
    spec = AgentSpec(
        {k: v[0] for k, v in obs_spec.items()},
        tuple(sorted(arm.spaces)),
        tuple(sorted(grip.spaces)),
        action_dim=int(env.action_space("arm").shape[0]),
        num_gripper_actions=int(env.action_space("gripper").n),
        gripper_command=bool(getattr(env, "gripper_command_in_proprio", False)) and "proprio" in obs_spec,
    )
    return spec, obs_spec


class EvaluationStopped(Exception):  # noqa: N818 - a stop request, not an error
    """A stop signal came during an evaluation: it ends after the current step, unlogged."""


def evaluate(
    policy: Policy,
    env,
    episodes: int,
    seed: int,
    deterministic_arm: bool = False,
    stop=None,
    progress=None,
    videos: int = 0,
) -> dict:
    """Success over `episodes` episodes without interventions; arm sampled (or its mean), gripper greedy (§5).
    `videos`: the first that many episodes' frames (render camera beside wrist) in the result's `videos`."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    successes, steps = 0, []
    outcomes = dict.fromkeys(OUTCOMES, 0)
    saved = policy.generator.get_state()
    policy.seed(seed)

    def act(obs: dict, info: dict) -> dict:
        a_c, a_d = policy.act(obs["arm"], obs["gripper"], deterministic_arm=deterministic_arm, greedy_gripper=True)
        return {"arm": a_c, "gripper": a_d}

    failures = dict.fromkeys(FAILURES, 0)
    trace = EpisodeTrace()
    clips: list[list[np.ndarray]] = []
    recorder = None

    def after(info: dict, gripper: int | None = None) -> None:  # on reset and after each step
        if gripper is None:
            trace.start(info)
        else:
            trace.step(gripper, info)
        if recorder is not None:
            recorder.capture()
        if stop is not None and stop.signal is not None:
            raise EvaluationStopped

    for i in range(episodes):
        if i < videos:
            from harc_marl.runtime.video import EpisodeFrames

            recorder = EpisodeFrames(env)
        else:
            recorder = None
        info, n = run_episode(
            env,
            act,
            seed=seed + i,
            on_reset=lambda _obs, info: after(info),
            on_step=lambda _obs, action, _r, _te, _tr, info: after(info, action["gripper"]),
        )
        success = info.get("is_success", 0.0) > 0.5
        successes += int(success)
        outcomes[episode_outcome(trace.max_stage, success)] += 1
        if not success:
            failures[trace.failure(success)] += 1
        steps.append(n)
        if recorder is not None:
            recorder.close()
            clips.append(recorder.frames)
        if progress is not None:
            progress(i + 1, episodes)
    policy.generator.set_state(saved)
    out = {
        "success_rate": successes / episodes,
        "episodes": episodes,
        "mean_steps": float(np.mean(steps)),
        **{f"outcome/{k}": v for k, v in outcomes.items()},
        **{f"failure/{k}": v for k, v in failures.items()},  # how the failed episodes failed (runtime/outcomes.py)
    }
    if videos:
        out["videos"] = clips
    return out


class LoadedRun(NamedTuple):
    cfg: RunConfig
    spec: AgentSpec
    core: AgentCore
    policy: Policy


def load_run(run_dir: str | Path, device: str | torch.device = "cpu") -> LoadedRun:
    """A run's config, its learner core as checkpointed, and a policy with the core's weights."""
    ck = checkpoint.load_run_checkpoint(Path(run_dir) / CKPT, map_location=device)
    cfg, spec = RunConfig.from_dict(ck["config"]), AgentSpec.from_dict(ck["spec"])
    core = AgentCore(spec, cfg.agent, device)
    core.load_training_state(ck["core"])
    policy = Policy(spec, cfg.agent, device)
    policy.load_weights(core.actor_weights(), core.iterations)
    return LoadedRun(cfg, spec, core, policy)


class RunInterrupted(SystemExit):
    """SIGINT / SIGTERM: the step finished, a checkpoint was written; exit code 128 + signal (130, 143)."""

    def __init__(self, step: int, signum: int, run_dir: Path):
        self.step, self.signum, self.run_dir = step, signum, run_dir
        super().__init__(128 + signum)


class StopSignals:
    """Within the block, SIGINT and SIGTERM only set `signal`; the loop (or an evaluation) stops after its
    current step and writes a checkpoint. A second signal stops at once (KeyboardInterrupt), the last
    checkpoint written is then the one to resume from."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signal: int | None = None
        self._old: dict = {}

    def _handle(self, signum, frame) -> None:
        if self.signal is not None:
            raise KeyboardInterrupt
        self.signal = signum

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            self._old = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._old.items():
            signal.signal(s, handler)


class Trainer:
    def __init__(
        self,
        cfg: RunConfig,
        run_dir: Path,
        make_env: Callable[[], object],
        make_eval_env: Callable[[], object],
        make_expert: Callable[[object], object],
        demo_path: Path | None,
        resume: bool = False,
    ):
        validate(cfg)
        self.cfg, self.run_dir, self.resume = cfg, Path(run_dir), resume
        t, a = cfg.train, cfg.agent
        if t.threads:
            torch.set_num_threads(t.threads)
        self.device = resolve_device(t.device)
        torch.manual_seed(t.seed)
        self.env = make_env()
        self.eval_env_factory = make_eval_env
        self.spec, obs_spec = spec_from_env(self.env)
        self.demo_buf = ReplayBuffer(t.buffer_capacity, obs_spec)
        self.policy_buf = ReplayBuffer(t.buffer_capacity, obs_spec)
        self.demo_header = None
        if demo_path is not None and not resume:
            self.demo_header = load_demos(demo_path, self.demo_buf, t.env, dataclasses.asdict(cfg.env))
        self.demo_transitions = len(self.demo_buf)
        self.demo_episodes = int(self.demo_header["episodes"]) if self.demo_header else 0
        self.demo_starts: list[int] = []  # buffer indices of the demos' first transitions (value probe, §5)
        if demo_path is not None and not resume:
            lengths = self.demo_header["episode_lengths"]
            self.demo_starts = [int(i) for i in np.concatenate([[0], np.cumsum(lengths)[:-1]])]
        self.demo_grasps = self.grasp_indices() if demo_path is not None and not resume else []
        self._grasp_signs: np.ndarray | None = None  # sign of Q(close) - Q(stay) there at the last log
        self.core = AgentCore(self.spec, a, self.device)
        self.policy = Policy(self.spec, a, self.device)
        self.policy.seed(t.seed + 1)
        self.transport = InProcessTransport()
        # the operator's 0 fields take the task's defaults; config.json records the numbers used
        defaults = task_defaults_for(t.operator, getattr(self.env, "operator_defaults", {}))
        cfg.operator = with_task_defaults(cfg.operator, defaults)
        operator = make_operator(t.operator, cfg.operator, make_expert, self.env)
        self.actor = ActorWorker(self.env, self.policy, operator, self.transport, seed=t.seed)
        sampler = MixedSampler(
            self.demo_buf, self.policy_buf, a.batch_size, a.demo_fraction, np.random.default_rng(t.seed + 2)
        )
        self.learner = Learner(self.core, self.demo_buf, self.policy_buf, sampler, self.transport, t.sync_every)
        self.learner.publish()
        self.averages = {k: RunningAverage(20) for k in ("success", "intervention_rate", "episode_steps")}
        self.env_step = 0
        self.episodes_done = 0
        self._eval_history: list[float] = []  # success of the evaluations so far (--stop-at)
        self._last_eval: dict | None = None
        self._stopped_early: int | None = None  # the step at which --stop-at ended training
        self._previous_buffers: dict[str, str] = {}  # the buffer files of the last checkpoint written
        self._elapsed_base, self._t0 = 0.0, time.perf_counter()  # wall seconds of training, across resumes
        self.collector = InProcessCollector(self.actor, self.learner)
        detector = getattr(self.env, "success_detector", None)
        self.detector = detector if getattr(detector, "review", None) is not None else None  # claims reviewed
        if t.actors:  # DESIGN §9: Ray actor processes collect, this process learns
            from harc_marl.runtime.distributed import make_pool

            pool = make_pool(cfg, self.run_dir, self.spec, make_env, make_expert)
            self.collector = RayCollector(pool, self.learner, self.run_dir)

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self) -> None:
        files = buffer_files(self.env_step)
        self.demo_buf.save(self.run_dir / files["demo"])
        self.policy_buf.save(self.run_dir / files["policy"])
        payload = {
            "buffers": files,
            "format": checkpoint.FORMAT,
            "version": 1,
            "env_step": self.env_step,
            "config": self.cfg.to_dict(),
            "spec": self.spec.to_dict(),
            "core": self.core.training_state(),
            **self.collector.state_dict(),  # "actor" (in-process) or "actors" (the Ray pool)
            "learner": checkpoint.to_saveable(self.learner.state_dict()),
            "averages": {k: v.state_dict() for k, v in self.averages.items()},
            "torch_rng": torch.get_rng_state(),
            "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
            "demo_transitions": self.demo_transitions,
            "demo_episodes": self.demo_episodes,
            "demo_starts": self.demo_starts,
            "demo_grasps": self.demo_grasps,
            "episodes_done": self.episodes_done,
            "elapsed_s": self.elapsed(),
        }
        if self.detector is not None:  # the claim pool and the retrained classifier (harc_marl/hil/claims.py)
            payload["claims"] = checkpoint.to_saveable(self.detector.review.state_dict())
            payload["claims_classifier"] = self.detector.classifier.net.state_dict()
        checkpoint.save(self.run_dir / CKPT, payload, keep_previous=True)
        self.collector.mark_durable()
        keep = {*files.values(), *self._previous_buffers.values()}  # this checkpoint's and the previous one's
        for old in [*self.run_dir.glob("demo_buffer_*.npz"), *self.run_dir.glob("policy_buffer_*.npz")]:
            if old.name not in keep:
                old.unlink()
        self._previous_buffers = files

    def load_checkpoint(self) -> None:
        ck = checkpoint.load_run_checkpoint(self.run_dir / CKPT, map_location=self.device)
        self._previous_buffers = dict(ck["buffers"])
        if AgentSpec.from_dict(ck["spec"]) != self.spec:
            raise ValueError("checkpoint was made for different observation shapes than this env's")
        self.demo_buf = ReplayBuffer.load(self.run_dir / ck["buffers"]["demo"])
        self.policy_buf = ReplayBuffer.load(self.run_dir / ck["buffers"]["policy"])
        self.learner.use_buffers(self.demo_buf, self.policy_buf)
        self.core.load_training_state(ck["core"])
        self.collector.load_state_dict(ck)
        self.learner.load_state_dict(checkpoint.from_saveable(ck["learner"]))
        for k, v in ck["averages"].items():
            self.averages[k].load_state_dict(v)
        torch.set_rng_state(ck["torch_rng"].cpu())
        if ck["cuda_rng"] and torch.cuda.is_available():
            torch.cuda.set_rng_state_all([s.cpu() for s in ck["cuda_rng"]])
        self.env_step = int(ck["env_step"])
        self.demo_transitions = int(ck["demo_transitions"])
        self.demo_episodes = int(ck.get("demo_episodes", 20))
        self.demo_starts = [int(i) for i in ck.get("demo_starts", [])]
        self.demo_grasps = [int(i) for i in ck.get("demo_grasps", [])]
        self.episodes_done = int(ck["episodes_done"])
        self._elapsed_base = float(ck.get("elapsed_s", 0.0))
        if self.detector is not None and "claims" in ck:
            self.detector.review.load_state_dict(checkpoint.from_saveable(ck["claims"]))
            self.detector.classifier.net.load_state_dict(ck["claims_classifier"])
        # the weight slot as it was: published this step (newer than the actor's copy) or the actor's copy
        if self.core.iterations % self.cfg.train.sync_every == 0 and self.core.iterations > self.policy.version:
            self.learner.publish()
        else:
            self.transport.publish(dict(self.policy.modules_.state_dict()), self.policy.version)

    # ------------------------------------------------------------------ run
    def run(self) -> dict:
        t = self.cfg.train
        self.run_dir.mkdir(parents=True, exist_ok=True)
        kept: list[dict] = []
        if self.resume:
            self.load_checkpoint()
            self.say(f"resuming {self.run_dir} from env step {self.env_step} of {t.steps}")
            if t.steps < self.env_step:
                raise ValueError(
                    f"--steps {t.steps} is below the checkpoint's step {self.env_step}: pass --steps >= {self.env_step}"
                )
            if t.steps == self.env_step and (self.run_dir / "eval.json").exists():
                raise ValueError(f"the run has finished its {t.steps} steps: pass a larger --steps to continue it")
            done = json.loads((self.run_dir / "eval.json").read_text()) if (self.run_dir / "eval.json").exists() else {}
            if done.get("stopped_early") and 0 < t.stop_at <= done.get("stop_at", 0):
                raise ValueError(
                    f"the run stopped at env step {self.env_step} (--stop-at {done['stop_at']}): pass a higher "
                    "--stop-at, or 0, to continue it"
                )
            kept = truncate_jsonl(self.run_dir / "metrics.jsonl", self.env_step)
            shutil.rmtree(self.run_dir / "tb", ignore_errors=True)  # rebuilt below from the kept records
        write_json_atomic(self.run_dir / "config.json", self.cfg.to_dict())
        record_start(self.run_dir, self.env_step, self.device)  # libraries and machine of this start
        logger = MetricsLogger(self.run_dir)
        self._logger = logger
        for r in kept:
            logger.log_tensorboard(r["kind"], r["step"], {k: v for k, v in r.items() if k not in ("kind", "step")})
        evaluated = {r["step"] for r in kept if r["kind"] == "eval"}
        for r in kept:  # --stop-at counts the evaluations before the resume too
            if r["kind"] == "eval":
                self._eval_history.append(float(r["success_rate"]))
        if self.resume and t.eval_every and 0 < self.env_step < t.steps:
            last = max(evaluated, default=0)  # the run was stopped during an evaluation that was due: redo it
            if self.env_step // t.eval_every > last // t.eval_every:
                result = self._evaluate()
                logger.log("eval", self.env_step, result)
                self._note_eval(result["success_rate"], self.env_step, result)
        with StopSignals() as stop:
            self._stop = stop
            return self._train(logger, stop)

    def _train(self, logger: MetricsLogger, stop: StopSignals) -> dict:
        t = self.cfg.train
        bar = None
        if t.progress:
            from tqdm import tqdm

            bar = tqdm(
                total=t.steps,
                initial=self.env_step,
                desc=f"{self.cfg.agent.method} {t.env}",
                unit="step",
                dynamic_ncols=True,
            )
        self._means = MetricMeans()
        self._bar = bar
        self._t0 = time.perf_counter()
        self._t_log, self._it_log = time.perf_counter(), self.core.iterations
        try:
            self._loop(logger, stop, bar)
        except NonFiniteLossError as err:
            logger.log("error", self.env_step, {"message": str(err)})
            logger.close()
            raise SystemExit(
                f"training stopped at env step {self.env_step}: {err}; the last checkpoint "
                f"({self.run_dir / CKPT}) is intact"
            ) from err
        finally:
            if bar is not None:
                bar.close()
            self._bar = None
            self.collector.shutdown()
        self.save_checkpoint()
        if self._stopped_early is not None:  # the evaluation that met --stop-at is the run's last
            result = {**self._last_eval, "stopped_early": True, "stop_at": t.stop_at}
        else:
            try:
                result = self._evaluate()
            except EvaluationStopped:  # the checkpoint above is the end of training; --resume redoes it
                self._interrupt(logger, stop, checkpoint=False)
            logger.log("eval", self.env_step, result)
            result["stopped_early"] = False
        result.update(
            env=t.env,
            method=self.cfg.agent.method,
            seed=t.seed,
            env_steps=self.env_step,
            episodes=self.episodes_done,
            demo_transitions=self.demo_transitions,
            intervened_transitions=self.learner.intervened_transitions,
            expert_episodes=expert_episodes(
                self.demo_transitions, self.learner.intervened_transitions, self.demo_episodes
            ),
        )
        report = self.collector.report()
        if report is not None:
            result["actors"] = report
            write_json_atomic(self.run_dir / "actors.json", {"env_step": self.env_step, **report})
        write_json_atomic(self.run_dir / "eval.json", result)
        logger.close()
        return result

    def _loop(self, logger: MetricsLogger, stop: StopSignals, bar) -> None:
        """The one schedule over any collector (DESIGN §3.5, §9): store what a round brought, at most one
        learner iteration per stored env step (in-process: exactly one after each step, deterministic),
        log, checkpoint and evaluate at their periods; a stop signal ends the run after the round."""
        t, collector = self.cfg.train, self.collector
        collector.start(self.core.actor_weights(), self.core.iterations)
        while self.env_step < t.steps and self._stopped_early is None:
            collector.heartbeat(self.env_step)
            try:
                items = collector.collect()
                self._store_round(logger, stop, bar, items)
            except ActorFailedError as err:
                logger.log("error", self.env_step, {"message": str(err)})
                raise SystemExit(f"training stopped at env step {self.env_step}: {err}") from err
            except RayNodeDiedError as err:  # no Ray call from here on: checkpoint and stop
                logger.log("error", self.env_step, {"message": f"Ray failed: {err}"})
                self.save_checkpoint()
                logger.close()
                raise SystemExit(
                    f"training stopped at env step {self.env_step}: Ray failed ({err}); checkpoint of env step "
                    f"{self.env_step} written to {self.run_dir / CKPT}: continue with --resume (a new Ray starts)"
                ) from err
            if stop.signal is not None:
                self._interrupt(logger, stop)

    def _store_round(self, logger: MetricsLogger, stop: StopSignals, bar, items: list) -> None:
        """Store one round's items: each one's env steps, a learner iteration if due, its episode's log
        line, the periodic log, checkpoint and evaluation; then hand the collector the newest weights."""
        t, collector = self.cfg.train, self.collector
        self._report_restarts(logger)
        stored = iterated = False
        for item in items:
            if self.env_step >= t.steps:  # the budget is spent: later episodes are not stored
                collector.skip()
                continue
            before = self.env_step
            self.env_step += collector.store(item)
            stored = True
            iterated = self._iterate_if_due() or iterated
            if item.summary is not None:
                self._log_episode(logger, collector.summary(item, self.core.iterations), bar)
            self._after_steps(logger, before, stop)
            if bar is not None:
                bar.update(self.env_step - before)
        if not stored:  # between polls: a poll costs ~1 ms, an iteration 10-100x that
            iterated = self._iterate_if_due()
        collector.after_round(stored, iterated)

    def _iterate_if_due(self) -> bool:
        """One learner iteration if fewer have run than env steps stored past `training_starts`."""
        if self.env_step - self.cfg.train.training_starts - self.core.iterations <= 0:
            return False
        self._add_learner_metrics(self.learner.iterate())
        return True

    def _report_restarts(self, logger: MetricsLogger) -> None:
        for event in self.collector.events:
            logger.log("actor_restart", self.env_step, event)
            pid = f" (pid {event['pid']})" if event["pid"] is not None else ""
            what = f"actor {event['actor']}{pid} {event['reason']}"
            self.say(f"env step {self.env_step}: {what}; replaced by a new one")
        self.collector.events.clear()

    def _add_learner_metrics(self, m: dict) -> None:
        self._means.add(m)

    def _log_episode(self, logger: MetricsLogger, summary: dict, bar) -> None:
        self.episodes_done += 1
        for k in self.averages:
            self.averages[k].add(summary[k])
        record = {
            **summary,
            "elapsed_s": self.elapsed(),
            **{f"avg20/{k}": v.mean for k, v in self.averages.items()},
            "expert_episodes": expert_episodes(
                self.demo_transitions, self.learner.intervened_transitions, self.demo_episodes
            ),
        }
        logger.log("episode", self.env_step, record)
        if self.detector is not None and self.detector.review.due:
            self._retrain_classifier(logger)
        if bar is not None:
            bar.set_postfix(
                success=f"{self.averages['success'].mean:.2f}",
                intervention=f"{self.averages['intervention_rate'].mean:.2f}",
            )

    def _after_steps(self, logger: MetricsLogger, before: int, stop: StopSignals) -> None:
        """Learner log, checkpoint and evaluation when env_step crossed a multiple of their periods."""
        t, step = self.cfg.train, self.env_step

        def crossed(every: int) -> bool:
            return bool(every) and step // every > before // every

        if crossed(t.log_every) and self._means.iterations:
            now = time.perf_counter()
            values = self._means.means()
            values["updates_per_s"] = (self.core.iterations - self._it_log) / max(now - self._t_log, 1e-9)
            values["critic_steps"] = self.core.critic_steps
            values["elapsed_s"], values["iterations"] = self.elapsed(), self.core.iterations
            values["demo_buffer"], values["policy_buffer"] = len(self.demo_buf), len(self.policy_buf)
            if self.demo_starts:
                values["value/demo_start_task"] = self.demo_start_value()
            if self.demo_grasps:
                values.update(self.grasp_advantage())
            if t.actors:
                values.update({f"actors/{k}": v for k, v in self.collector.counts.items()})
                values["actors/updates_per_env_step"] = self.core.iterations / max(step - t.training_starts, 1)
            logger.log("learner", step, values)
            self._means.reset()
            self._t_log, self._it_log = now, self.core.iterations
        if crossed(t.checkpoint_every):
            self.save_checkpoint()
        if crossed(t.eval_every) and step < t.steps:
            try:
                result = self._evaluate()
            except EvaluationStopped:  # --resume redoes the evaluation that was due
                self._interrupt(logger, stop)
            logger.log("eval", step, result)
            self._note_eval(result["success_rate"], step, result)

    def _note_eval(self, success: float, step: int, result: dict | None = None) -> None:
        """`--stop-at`: training ends once two evaluations in a row reached it (the same rule for every method)."""
        self._eval_history.append(float(success))
        self._last_eval = result
        stop_at = self.cfg.train.stop_at
        if stop_at > 0 and len(self._eval_history) >= 2 and min(self._eval_history[-2:]) >= stop_at:
            self._stopped_early = step
            self.say(f"env step {step}: two evaluations in a row reached {stop_at:.2f}: training stops (--stop-at)")

    def _interrupt(self, logger: MetricsLogger, stop: StopSignals, checkpoint: bool = True) -> None:
        if checkpoint:
            self.save_checkpoint()
        logger.log("interrupted", self.env_step, {"signal": stop.signal})
        logger.close()
        raise RunInterrupted(self.env_step, stop.signal, self.run_dir)

    def elapsed(self) -> float:
        """Wall-clock seconds this run has trained, summed over resumes (evaluations included)."""
        return self._elapsed_base + time.perf_counter() - self._t0

    def demo_start_value(self) -> float:
        """The critic's task value at the demos' first states under the current actors (arm mean)."""
        starts = np.asarray(self.demo_starts, np.int64)
        obs = to_torch({"obs": self.demo_buf.gather(starts)["obs"]}, self.device)["obs"]
        with torch.no_grad():
            return float(self.core.task_value(obs).mean())

    def grasp_indices(self) -> list[int]:
        """Demo-buffer indices of the demonstrations' grasps: `close` executed while the gripper was open."""
        tr = self.demo_buf.transitions()
        grasp = (tr["a_d"] == CLOSE) & (tr["switch_penalty"] != 0)
        return [int(i) for i in np.flatnonzero(grasp)]

    def grasp_advantage(self) -> dict:
        """Q(close) - Q(stay) of the values the gripper acts on, at the demos' grasp states (DESIGN §5):
        mean, share positive, and the share whose sign is the same as at the last log line."""
        idx = np.asarray(self.demo_grasps, np.int64)
        obs = to_torch({"obs": self.demo_buf.gather(idx)["obs"]}, self.device)["obs"]
        with torch.no_grad():
            q = self.core.gripper_values(obs)
        adv = (q[:, CLOSE] - q[:, STAY]).cpu().numpy()
        signs = adv > 0
        out = {"value/grasp_advantage": float(adv.mean()), "value/grasp_advantage_positive": float(signs.mean())}
        if self._grasp_signs is not None and len(self._grasp_signs) == len(signs):
            out["value/grasp_advantage_sign_kept"] = float((signs == self._grasp_signs).mean())
        self._grasp_signs = signs
        return out

    def _evaluate(self) -> dict:
        t = self.cfg.train
        env = self.eval_env_factory()
        devices = [self.device.index or 0] if self.device.type == "cuda" else []
        with torch.random.fork_rng(devices=devices):  # evaluation never shifts the training random streams
            result = self._evaluate_on(env, t)
        if not getattr(self.env, "restorable", True):
            # one real robot: the evaluation moved it, so the training episode it interrupted ends here
            self.env.agents = []
        return result

    def _write_videos(self, clips: list, fps: float) -> None:
        """The evaluation's first episodes as mp4 under videos/ and as TensorBoard videos (eval/video_<i>)."""
        from harc_marl.runtime.video import add_tensorboard_video, write_mp4

        for i, frames in enumerate(clips):
            write_mp4(self.run_dir / "videos" / f"eval_{self.env_step:09d}_ep{i}.mp4", frames, fps)
            tb = getattr(getattr(self, "_logger", None), "_tb", None)
            if tb is not None:
                add_tensorboard_video(tb, f"eval/video_{i}", frames, self.env_step, fps)

    def _retrain_classifier(self, logger: MetricsLogger) -> None:
        """Fine-tune the success classifier on its reviewed claims, here, between two episodes (docs/design.md
        §6); the record goes to metrics.jsonl and the weights to classifier_retrained.pt."""
        d = self.detector
        record = d.review.retrain(d.classifier, d.path)
        d.classifier.save(self.run_dir / "classifier_retrained.pt")
        logger.log("classifier", self.env_step, record)
        self.say(
            f"env step {self.env_step}: classifier retrained ({record['claims_labelled']} claims labelled, "
            f"{record['false_claims']} false; pool accuracy {record['pool_accuracy_before']:.2f} -> "
            f"{record['pool_accuracy_after']:.2f}; {record['seconds']:.0f} s)"
        )

    def say(self, message: str) -> None:
        """A progress line: above the progress bar, or on stderr when there is none."""
        bar = getattr(self, "_bar", None)
        if bar is not None:
            bar.write(message, file=sys.stderr)
        else:
            print(message, file=sys.stderr, flush=True)

    def _evaluate_on(self, env, t) -> dict:
        n, bar, stop = t.eval_episodes, getattr(self, "_bar", None), getattr(self, "_stop", None)
        self.say(f"env step {self.env_step}: evaluating {n} episodes with the arm sampled, {n} with its mean")

        def progress(part: int):
            def show(done: int, total: int) -> None:
                if bar is not None:
                    bar.set_description_str(f"evaluating {part * total + done}/{2 * total}")

            return show

        try:
            seed = 10_000 + t.seed * 1000
            sampled = evaluate(
                self.policy_for_eval(), env, n, seed=seed, stop=stop, progress=progress(0), videos=t.eval_video
            )
            self._write_videos(sampled.pop("videos", []), getattr(getattr(env, "robot", None), "control_hz", 10.0))
            det = evaluate(
                self.policy_for_eval(), env, n, seed=seed, deterministic_arm=True, stop=stop, progress=progress(1)
            )
        finally:
            env.close()
            if bar is not None:
                bar.set_description_str(f"{self.cfg.agent.method} {t.env}")
        self.say(
            f"env step {self.env_step}: eval success {sampled['success_rate']:.2f} "
            f"(deterministic arm {det['success_rate']:.2f})"
        )
        return {
            "elapsed_s": self.elapsed(),
            "success_rate": sampled["success_rate"],
            "success_rate_deterministic_arm": det["success_rate"],
            "mean_steps": sampled["mean_steps"],
            "eval_episodes": t.eval_episodes,
            **{k: v for k, v in sampled.items() if k.startswith(("outcome/", "failure/"))},
        }

    def policy_for_eval(self) -> Policy:
        """A policy with the learner's newest weights (the actor's copy may lag by < sync_every)."""
        p = Policy(self.spec, self.cfg.agent, self.device)
        p.load_weights(self.core.actor_weights(), self.core.iterations)
        return p
