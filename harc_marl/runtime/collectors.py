"""Where the trainer's transitions come from (docs/design.md §3.5, §9): one `Collector` seam, two kinds.

The trainer's one loop asks its collector for items (`collect`), stores each (`store`, which returns the
env steps it added to the buffers), then learns, logs and checkpoints; it never asks which kind it has.
- `InProcessCollector`: the default, deterministic schedule: one actor step in this process per round.
- `RayCollector` (`--actors N`): Ray actor processes collect; a round is one non-blocking poll and its
  items are whole episodes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from harc_marl.data import checkpoint
from harc_marl.data.safe_io import write_json_atomic
from harc_marl.runtime.loop import ActorWorker, Learner


@dataclass
class Collected:
    """One item of a round: the episode summary it ends with (None mid-episode) and, for a Ray
    episode, its transport messages and the policy versions that acted."""

    summary: dict | None
    messages: list = field(default_factory=list)
    versions: list = field(default_factory=list)
    actor: int | None = None


class InProcessCollector:
    """One env step of the in-process actor per round (DESIGN §3.5)."""

    def __init__(self, actor: ActorWorker, learner: Learner):
        self.actor, self.learner = actor, learner
        self.events: list = []  # no actor processes: nothing restarts
        self.counts: dict = {}

    def start(self, weights, iterations: int) -> None:
        pass

    def heartbeat(self, env_step: int) -> None:
        pass

    def collect(self) -> list[Collected]:
        return [Collected(self.actor.step())]

    def store(self, item: Collected) -> int:
        return self.learner.ingest()

    def summary(self, item: Collected, iterations: int) -> dict:
        return item.summary

    def skip(self) -> None:
        pass  # one step per round: the loop never collects past its budget

    def after_round(self, stored: bool, iterated: bool) -> None:
        pass  # the actor reads the weight slot itself

    def state_dict(self) -> dict:
        return {"actor": checkpoint.to_saveable(self.actor.state_dict()), "actors": None}

    def load_state_dict(self, ck: dict) -> None:
        if ck.get("actor") is not None:  # None: written with --actors; the in-process actor starts an episode
            self.actor.load_state_dict(checkpoint.from_saveable(ck["actor"]))

    def mark_durable(self) -> None:
        pass

    def report(self) -> dict | None:
        return None

    def shutdown(self) -> None:
        pass


class RayCollector:
    """Ray actors collect (DESIGN §9); a round is one poll that never waits on an actor."""

    def __init__(self, pool, learner: Learner, run_dir: Path):
        self.pool, self.learner, self.run_dir = pool, learner, Path(run_dir)
        self._state: dict | None = None  # the checkpoint's pool state, for reconnecting on start
        self._status_at = 0.0

    @property
    def events(self) -> list:
        return self.pool.events

    @property
    def counts(self) -> dict:
        return self.pool.counts

    def start(self, weights, iterations: int) -> None:
        self.pool.start(weights, iterations, self._state)

    def heartbeat(self, env_step: int) -> None:
        """actors.json about once a second: which process is which actor, for people and tests."""
        if time.monotonic() - self._status_at > 1.0:
            write_json_atomic(self.run_dir / "actors.json", {"env_step": env_step, **self.pool.report()})
            self._status_at = time.monotonic()

    def collect(self) -> list[Collected]:
        episodes = self.pool.collect(wait=0.0)
        return [Collected(ep.summary, ep.messages, ep.versions, ep.actor) for ep in episodes]

    def store(self, item: Collected) -> int:
        for m in item.messages:
            self.learner.transport.send(m)
        return self.learner.ingest()

    def summary(self, item: Collected, iterations: int) -> dict:
        lag = [iterations - v for v in item.versions]
        return {**item.summary, "actor": item.actor, "policy_lag_mean": sum(lag) / len(lag)}

    def skip(self) -> None:
        """An episode that arrived after the budget was spent: counted, not stored."""
        self.pool.counts["beyond_budget_episodes"] = self.pool.counts.get("beyond_budget_episodes", 0) + 1

    def after_round(self, stored: bool, iterated: bool) -> None:
        latest = self.learner.transport.latest(self.pool.version)
        if latest is not None:
            self.pool.publish(*latest)
        if not stored and not iterated:
            time.sleep(0.002)  # waiting for data

    def state_dict(self) -> dict:
        # the actors' episodes restart on resume; the pool records what they may resend
        return {"actor": None, "actors": self.pool.state_dict()}

    def load_state_dict(self, ck: dict) -> None:
        self._state = ck.get("actors")
        if self._state:
            self.pool.load_counts(self._state)

    def mark_durable(self) -> None:
        self.pool.mark_durable()

    def report(self) -> dict | None:
        return self.pool.report()

    def shutdown(self) -> None:
        self.pool.shutdown()
