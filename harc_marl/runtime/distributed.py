"""Several actors, one learner: asynchronous, fault-tolerant actor processes on Ray (DESIGN §9).

Each actor is a Ray actor process with its own env, operator and policy copy (`ActorProcess`); it
steps in a thread of its own and never waits for the learner. The learner owns buffers, agent,
checkpoints and logs and talks to every actor with one call, never blocking on it (`ActorPool`):

    poll(received, durable, weights, version) -> {chunks, incarnation, pid, steps, idle_s, version, error}

- A *chunk* is (seq, messages, versions): the transitions of at most `chunk_steps` steps, ending at the
  latest at an episode's end, with the policy version that produced each step. The actor returns every
  chunk with seq > `received` (a lost answer is simply sent again) and frees those with seq <= `durable`
  (already in a learner checkpoint; for local actors, which end with the learner, what it received), so a
  restarted learner that reconnects to the same actors (named,
  detached actors on a running cluster) has them resend what its checkpoint lacks: no transition is
  stored twice, none the learner acknowledged is lost.
- The learner stages chunks per actor and files an episode into the replay buffers only when its end
  arrives, so the buffers' frame chains never interleave and a dead actor's partial episode is dropped
  (and counted), never half-stored.
- Weights go out with one `ray.put` per version; its reference rides on the polls of actors that report
  an older version, and all of them read the same object.
- Faults: an actor that died (`kill -9`: `RayActorError`), did not start within `start_timeout`, did not
  answer a poll within `deadline` seconds once started (hung process), made no env step for `deadline`
  seconds (hung env) or reported an exception is killed and replaced by a new incarnation;
  `max_failures` replacements in a row without a committed episode stop training with the last error.
- Ray itself failing (its node gone: the raylet process killed, or the cluster marking the node dead) is
  checked before every poll and weight publication, and again when a Ray call fails (the node can go between
  the check and the call): `RayNodeDiedError` names the cause, and the trainer writes its checkpoint and stops
  without another Ray call (which could end the process). Each answer is copied out of Ray's object store as
  it arrives (`owned`): a view of that store released after the raylet died ends the process in Ray's own code.

Ray is imported lazily: `pip install "harc-marl[ray]"`; without it `require_ray` says so.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import hashlib
import os
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch

from harc_marl.agents.core import AgentSpec
from harc_marl.agents.policy import Policy
from harc_marl.config import AgentConfig, parse_resources
from harc_marl.runtime.loop import ActorWorker

INSTALL_HINT = 'pip install "harc-marl[ray]"'


def require_ray():
    """The `ray` module, or a clear error that says how to install it."""
    try:
        import ray
    except ImportError as err:
        raise SystemExit(f"--actors needs Ray, which is not installed: {INSTALL_HINT}") from err
    return ray


# ---------------------------------------------------------------------- the actor side
class _Outbox:
    """The `Transport` an `ActorWorker` sends to inside an actor process: it fills the current chunk."""

    def __init__(self):
        self.messages: list[tuple] = []
        self.weights: tuple[dict, int] | None = None

    def send(self, message: tuple) -> None:
        self.messages.append(message)

    def latest(self, have_version: int) -> tuple[dict, int] | None:
        w = self.weights
        return w if w is not None and w[1] > have_version else None


class ActorProcess:
    """One actor (run as a Ray actor): env, operator and policy copy, stepping in its own thread."""

    def __init__(
        self,
        index: int,
        incarnation: str,
        seed: int,
        make_env: Callable[[], object],
        make_operator: Callable[[object], object],
        spec: dict,
        agent_cfg: dict,
        weights: dict,
        version: int,
        chunk_steps: int = 20,
        rate: float = 0.0,
        max_backlog: int = 50_000,
    ):
        torch.set_num_threads(1)
        self.index, self.incarnation, self.chunk_steps = index, incarnation, int(chunk_steps)
        self.rate, self.max_backlog = float(rate), int(max_backlog)
        self.outbox = _Outbox()
        self.worker: ActorWorker | None = None
        self._build = (make_env, make_operator, spec, agent_cfg, weights, version, seed)
        self.chunks: list[dict] = []
        self.versions: list[int] = []  # policy version of each step of the current chunk
        self.seq, self.steps, self.backlog = -1, 0, 0
        self.last_step = time.monotonic()
        self.error: str | None = None
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._run, name=f"harc-actor-{index}", daemon=True)
        self.thread.start()

    def _seal(self) -> None:
        """Close the current chunk (called with the lock held)."""
        if not self.outbox.messages:
            return
        self.seq += 1
        steps = sum(m[0] == "step" for m in self.outbox.messages)
        self.chunks.append({"seq": self.seq, "messages": self.outbox.messages, "versions": self.versions})
        self.backlog += steps
        self.outbox.messages, self.versions = [], []

    def _make_worker(self) -> ActorWorker:
        """Env, operator and policy, built in the stepping thread: a GL context (pixels) is bound to the
        thread that made it."""
        make_env, make_operator, spec, agent_cfg, weights, version, seed = self._build
        self.env = make_env()
        policy = Policy(AgentSpec.from_dict(spec), AgentConfig(**agent_cfg), "cpu")
        policy.seed(seed + 1)
        policy.load_weights(weights, version)
        self._build = None
        return ActorWorker(self.env, policy, make_operator(self.env), self.outbox, seed=seed)

    def _run(self) -> None:
        try:
            worker = self._make_worker()
            with self.lock:
                self.worker, self.last_step = worker, time.monotonic()
            while True:  # until Ray kills the process
                if self.backlog >= self.max_backlog:  # no learner has polled for long: do not grow without bound
                    time.sleep(0.05)
                    continue
                t0 = time.monotonic()
                with self.lock:
                    version = self.worker.policy.version
                summary = self.worker.step()
                with self.lock:
                    self.versions.append(version)
                    self.steps += 1
                    self.last_step = time.monotonic()
                    if summary is not None:
                        self.outbox.send(("end", summary))
                    if summary is not None or len(self.versions) >= self.chunk_steps:
                        self._seal()
                if self.rate > 0:
                    time.sleep(max(0.0, 1.0 / self.rate - (time.monotonic() - t0)))
        except BaseException:  # reported to the learner by the next poll, which replaces this actor
            self.error = traceback.format_exc(limit=6)

    def poll(self, received: int, durable: int, weights: dict | None = None, version: int = -1) -> dict:
        with self.lock:
            have = self.worker.policy.version if self.worker else -1
            if weights is not None and version > have:
                self.outbox.weights = (weights, version)
            kept = [c for c in self.chunks if c["seq"] > durable]
            self.backlog -= sum(sum(m[0] == "step" for m in c["messages"]) for c in self.chunks if c["seq"] <= durable)
            self.chunks = kept
            return {
                "chunks": [c for c in kept if c["seq"] > received],
                "incarnation": self.incarnation,
                "pid": os.getpid() if self.worker or self.error else None,  # None: still building the env
                "steps": self.steps,
                "idle_s": time.monotonic() - self.last_step if self.worker else 0.0,
                "version": have,
                "error": self.error,
            }


# ---------------------------------------------------------------------- the learner side
@dataclass
class Episode:
    """A whole episode from one actor, in the learner's message format (see `loop.Learner.ingest`)."""

    actor: int
    messages: list[tuple]
    summary: dict
    versions: list[int]

    @property
    def steps(self) -> int:
        return len(self.versions)


@dataclass
class _Slot:
    index: int
    handle: object = None
    incarnation: str = ""
    received: int = -1  # newest chunk seq staged or committed
    committed: int = -1  # newest chunk seq whose episode is in the replay buffers
    durable: int = -1  # newest chunk seq in a learner checkpoint
    staging: list = field(default_factory=list)
    versions: list = field(default_factory=list)
    pending: object = None  # the ObjectRef of the poll in flight
    reconnect: dict | None = None  # the checkpoint's record of this slot, until the first answer
    pending_since: float = 0.0
    answered: float = 0.0  # when the last answer arrived
    started: float = 0.0
    version: int = -1
    pid: int | None = None
    steps: int = 0
    failures: int = 0  # replacements in a row without a committed episode
    episodes: int = 0


class ActorFailedError(RuntimeError):
    """An actor slot kept failing: the run cannot collect data."""


class RayNodeDiedError(RuntimeError):
    """Ray itself failed: the node of this learner's Ray is gone (its raylet process exited, or the cluster
    marked it dead). No actor can be replaced and the next Ray call may end this process, so the trainer
    makes none: it writes its checkpoint and stops (a `--resume` starts a new Ray)."""


def owned(answer):
    """`answer` with its arrays copied out of Ray's shared-memory object store. `ray.get` returns numpy arrays
    as read-only views of that store; releasing the last view of one (whenever the replay buffer or the staging
    of an episode lets it go) writes to the raylet's socket, and once the raylet is gone Ray ends this process
    there ("the connection to the plasma store is failed", exit 1) before `check_node` can name the cause and a
    checkpoint be written. Copied at once, every view is released inside the poll, right after that check."""
    return copy.deepcopy(answer)


def process_alive(pid: int) -> bool:
    """Whether process `pid` runs (a zombie, exited but not yet reaped, counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:  # no /proc (macOS): the signal test said it runs
        return True


def raylet_watch(ray, every: float = 1.0) -> Callable[[], str | None]:
    """A check of the node this process's Ray runs on: the cause if it is gone, else None. Where this
    process started Ray, the raylet's process is watched (a few microseconds a call); joined to a cluster,
    the cluster's view of this node, asked at most every `every` seconds."""
    try:
        procs = ray._private.worker._global_node.all_processes.get("raylet") or []
        pid = procs[0].process.pid if procs else None
    except Exception:  # a private API: without it, the cluster's view
        pid = None
    if pid is not None:
        return lambda: None if process_alive(pid) else f"Ray's raylet (pid {pid}) exited"
    node_id = ray.get_runtime_context().get_node_id()
    last = {"at": 0.0, "cause": None}

    def ask() -> str | None:
        if last["cause"] is None and time.monotonic() - last["at"] >= every:
            last["at"] = time.monotonic()
            alive = {n["NodeID"]: n["Alive"] for n in ray.nodes()}
            if not alive.get(node_id, False):
                last["cause"] = f"the cluster marked this learner's Ray node {node_id[:12]} dead"
        return last["cause"]

    return ask


class ActorPool:
    """N actor processes polled without blocking; replaced when dead or hung (module docstring).

    `make_actor(index, incarnation, weights, version, name)` creates the Ray actor handle.
    """

    def __init__(
        self,
        n: int,
        make_actor: Callable,
        deadline: float = 30.0,
        max_failures: int = 3,
        names: Callable[[int], str] | None = None,
        start_timeout: float = 120.0,
        poll_interval: float = 0.02,
        node_check: Callable[[], str | None] | None = None,
    ):
        self.ray = require_ray()
        self.node_check = node_check  # the cause when Ray's node is gone (`raylet_watch`), else None
        self.node_failure: str | None = None
        if n < 1:
            raise ValueError(f"actors must be >= 1, got {n}")
        self.make_actor, self.deadline, self.max_failures, self.names = make_actor, deadline, max_failures, names
        self.start_timeout = max(start_timeout, deadline)  # building an env and a policy takes seconds
        self.poll_interval = poll_interval
        self.slots = [_Slot(i) for i in range(n)]
        self.weights_ref, self.version = None, -1
        self.counts = {"restarts": 0, "dropped_episodes": 0, "dropped_transitions": 0, "duplicate_chunks": 0}
        self.events: list[dict] = []  # restarts and their reasons not yet in the metrics log
        self.history: list[dict] = []

    # ---------------------------------------------------------------- lifecycle
    def start(self, weights: dict, version: int, state: dict | None = None) -> None:
        """Create (or, with names on a running cluster, reconnect to) every actor."""
        self.publish(weights, version)
        saved = {s["index"]: s for s in (state or {}).get("slots", [])}
        with self._ray_calls():
            for slot in self.slots:
                self._spawn(slot, reconnect=saved.get(slot.index))

    def _spawn(self, slot: _Slot, reconnect: dict | None = None) -> None:
        """A new actor, or with names the one still running under the slot's name: its first answer says
        which (a reconnected actor keeps the incarnation of the checkpoint and resends what it lacks)."""
        slot.incarnation = uuid.uuid4().hex[:12]
        name = self.names(slot.index) if self.names else None
        slot.handle = self.make_actor(slot.index, slot.incarnation, self.weights_ref, self.version, name)
        slot.reconnect = reconnect
        slot.received = slot.committed = slot.durable = -1
        slot.staging, slot.versions, slot.pending, slot.version, slot.pid = [], [], None, -1, None
        slot.started = time.monotonic()

    def _adopt(self, slot: _Slot, incarnation: str) -> bool:
        """The first answer after (re)connecting: True when the answering actor is the slot's."""
        saved, slot.reconnect = slot.reconnect, None
        if incarnation == slot.incarnation:
            return True
        if saved is not None and incarnation == saved["incarnation"]:  # the actor outlived the learner
            slot.incarnation = incarnation
            slot.received = slot.committed = slot.durable = int(saved["durable"])
            self.counts["reconnected"] = self.counts.get("reconnected", 0) + 1
            return True
        return False

    def check_node(self, after: BaseException | None = None) -> None:
        """Raise RayNodeDiedError when Ray's node is gone (before any Ray call that would need it, and
        `after` one failed: the raylet can die between the check and the call)."""
        cause = self.node_failure or (self.node_check() if self.node_check else None)
        if cause:
            self.node_failure = cause
            raise RayNodeDiedError(cause) from after

    @contextlib.contextmanager
    def _ray_calls(self):
        """Ray calls behind `check_node`: whatever one of them raises, a node that went meanwhile is named
        as the cause (RayNodeDiedError), not the call or an actor."""
        self.check_node()
        try:
            yield
        except RayNodeDiedError:
            raise
        except Exception as err:
            self.check_node(after=err)
            raise

    def publish(self, weights: dict, version: int) -> None:
        """One `ray.put` of the newest actor weights; polls hand its reference to actors that lag."""
        with self._ray_calls():
            if version > self.version:
                self.weights_ref, self.version = self.ray.put(weights), version

    def _replace(self, slot: _Slot, reason: str) -> None:
        event = {"actor": slot.index, "reason": reason, "pid": slot.pid}
        self.events.append(event)
        self.history.append(event)
        self.counts["restarts"] += 1
        self.counts["dropped_episodes"] += 1  # an actor always has an episode in progress
        self.counts["dropped_transitions"] += len(slot.versions)
        slot.failures += 1
        if slot.failures > self.max_failures:
            raise ActorFailedError(f"actor {slot.index} failed {slot.failures} times in a row; last: {reason}")
        try:
            self.ray.kill(slot.handle, no_restart=True)
        except Exception:  # already gone
            pass
        if self.names:  # a named actor's name is free only once it is dead
            self._wait_dead(slot)
        self._spawn(slot, reconnect=None)

    def _wait_dead(self, slot: _Slot, timeout: float = 10.0) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                self.ray.get_actor(self.names(slot.index), namespace="harc")
            except ValueError:
                return
            time.sleep(0.05)

    def shutdown(self) -> None:
        if self.node_failure:  # Ray is gone with its node: a call now could end this process
            return
        for slot in self.slots:
            try:
                self.ray.kill(slot.handle, no_restart=True)
            except Exception:
                pass

    # ---------------------------------------------------------------- polling
    def collect(self, wait: float = 0.0) -> list[Episode]:
        """Issue polls to idle slots, take the answers that arrived (waiting at most `wait` s), detect
        faults; the episodes that ended since the last call, in arrival order. RayNodeDiedError when Ray's node
        is gone (no actor could be replaced)."""
        with self._ray_calls():
            return self._poll(wait)

    def _poll(self, wait: float) -> list[Episode]:
        ray, now = self.ray, time.monotonic()
        for slot in self.slots:
            # at most one poll per `poll_interval`: each answer costs the actor's stepping thread some GIL time
            if slot.pending is None and now - slot.answered >= self.poll_interval:
                lagging = slot.version < self.version
                # unnamed (local) actors end with the learner, so nothing is kept for a reconnect: free on receipt
                free = slot.durable if self.names else slot.received
                slot.pending = slot.handle.poll.remote(
                    slot.received, free, self.weights_ref if lagging else None, self.version
                )
                slot.pending_since = now
        refs = [s.pending for s in self.slots if s.pending is not None]
        ready, _ = ray.wait(refs, num_returns=len(refs), timeout=wait) if refs else ([], None)
        ready = set(ready)
        episodes: list[Episode] = []
        for slot in self.slots:
            if slot.pending is None:
                continue
            if slot.pending not in ready:
                if slot.pid is None and time.monotonic() - slot.started > self.start_timeout:
                    self._replace(slot, f"not started within {self.start_timeout:g} s (resources not in the cluster?)")
                elif slot.pid is not None and time.monotonic() - slot.pending_since > self.deadline:
                    self._replace(slot, f"no answer to a poll within {self.deadline:g} s (hung)")
                continue
            ref, slot.pending, slot.answered = slot.pending, None, time.monotonic()
            try:
                answer = owned(ray.get(ref))
            except ray.exceptions.RayActorError as err:
                self.check_node(after=err)  # every actor dies with the node: not theirs to be replaced
                self._replace(slot, f"actor died ({type(err).__name__})")
                continue
            except ray.exceptions.RayTaskError as err:
                self._replace(slot, f"poll raised: {err}")
                continue
            if slot.reconnect is not None or answer["incarnation"] != slot.incarnation:
                if not self._adopt(slot, answer["incarnation"]):
                    self._replace(slot, "the actor under this name belongs to no checkpoint of this run")
                    continue
            slot.pid, slot.steps, slot.version = answer["pid"], answer["steps"], answer["version"]
            if slot.pid is None and time.monotonic() - slot.started > self.start_timeout:
                self._replace(slot, f"env not built within {self.start_timeout:g} s")
                continue
            for chunk in answer["chunks"]:
                episodes += self._stage(slot, chunk)
            if answer["error"]:
                self._replace(slot, "actor raised:\n" + answer["error"])
            elif answer["idle_s"] > self.deadline:
                self._replace(slot, f"no env step for {answer['idle_s']:.1f} s (hung env)")
        return episodes

    def _stage(self, slot: _Slot, chunk: dict) -> list[Episode]:
        if chunk["seq"] <= slot.received:
            self.counts["duplicate_chunks"] += 1
            return []
        if chunk["seq"] != slot.received + 1:
            raise RuntimeError(f"actor {slot.index}: chunk {chunk['seq']} after {slot.received} (a chunk was lost)")
        slot.received = chunk["seq"]
        out = []
        versions = iter(chunk["versions"])
        for m in chunk["messages"]:
            if m[0] == "end":
                out.append(Episode(slot.index, slot.staging, m[1], slot.versions))
                slot.staging, slot.versions = [], []
                slot.committed, slot.failures = chunk["seq"], 0
                slot.episodes += 1
            else:
                slot.staging.append(m)
                if m[0] == "step":
                    slot.versions.append(next(versions))
        return out

    # ---------------------------------------------------------------- checkpoints
    def mark_durable(self) -> None:
        """Everything committed so far is in a checkpoint: actors may free it."""
        for slot in self.slots:
            slot.durable = slot.committed

    def state_dict(self) -> dict:
        """What a checkpoint needs to reconnect: per slot its incarnation and newest durable chunk."""
        return {
            "slots": [{"index": s.index, "incarnation": s.incarnation, "durable": s.committed} for s in self.slots],
            "counts": dict(self.counts),
        }

    def load_counts(self, state: dict) -> None:
        self.counts.update(state.get("counts", {}))

    def report(self) -> dict:
        """Counts and, per actor, its process id, env steps, episodes filed and policy version."""
        per_actor = [
            {"actor": s.index, "pid": s.pid, "steps": s.steps, "episodes": s.episodes, "version": s.version}
            for s in self.slots
        ]
        return {**self.counts, "events": self.history[-20:], "per_actor": per_actor}


# ---------------------------------------------------------------------- wiring (used by the Trainer)
def make_pool(cfg, run_dir, spec: AgentSpec, make_env: Callable, make_expert: Callable) -> ActorPool:
    """Start or join Ray and return the pool of `cfg.train.actors` actors for this run (DESIGN §9).

    Local (no `ray_address`): a Ray instance of this process with enough CPUs for every actor.
    On a cluster (`--ray-address auto|HOST:PORT`): actors are named after the run directory and detached,
    so a learner restarted with `--resume` reconnects to them; `actor_resources` places them (e.g. on
    the node started with `ray start --resources '{"robot_ur5e": 1}'`)."""
    from harc_marl.hil.operator import make_operator

    ray = require_ray()
    t = cfg.train
    resources = parse_resources(t.actor_resources)
    if not ray.is_initialized():
        if t.ray_address:
            ray.init(address=t.ray_address, namespace="harc", log_to_driver=False)
        else:
            ray.init(
                num_cpus=max(os.cpu_count() or 1, t.actors),
                resources={k: v * t.actors for k, v in resources.items()},
                object_store_memory=512 * 1024**2,
                include_dashboard=False,
                namespace="harc",
                log_to_driver=False,
            )
    remote_cls = ray.remote(ActorProcess)
    run_id = hashlib.sha1(str(Path(run_dir).resolve()).encode()).hexdigest()[:10]
    names = (lambda i: f"run-{run_id}-actor{i}") if t.ray_address else None
    operator_factory = functools.partial(make_operator, t.operator, cfg.operator, make_expert)
    generations: dict[int, int] = {}
    agent_cfg = dataclasses.asdict(cfg.agent)

    def make_actor(index: int, incarnation: str, weights_ref, version: int, name: str | None):
        generation = generations[index] = generations.get(index, -1) + 1
        opts: dict = {"num_cpus": 1, "max_restarts": 0}
        if resources:
            opts["resources"] = resources
        if name:
            opts.update(name=name, namespace="harc", lifetime="detached", get_if_exists=True)
        return remote_cls.options(**opts).remote(
            index,
            incarnation,
            t.seed + 1000 * (index + 1) + 100_000 * generation,  # every actor and replacement its own episodes
            make_env,
            operator_factory,
            spec.to_dict(),
            agent_cfg,
            weights_ref,
            version,
            t.actor_chunk,
            t.actor_rate,
        )

    return ActorPool(t.actors, make_actor, deadline=t.actor_deadline, names=names, node_check=raylet_watch(ray))
