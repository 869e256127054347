"""Several actors, one learner on Ray (issue #13, DESIGN §9): the pool's protocol on a fake Ray, then real
runs with 2 local Ray actors: to the end, kill -9 of an actor, a hung (stopped) actor, a learner restart."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from harc_marl.data import checkpoint
from harc_marl.data.replay import ReplayBuffer
from harc_marl.runtime import distributed
from harc_marl.runtime.distributed import ActorFailedError, ActorPool, RayNodeDiedError
from harc_marl.runtime.metrics import read_jsonl
from tests.agent_fixtures import SMALL_RUN_FLAGS

SMALL = SMALL_RUN_FLAGS
QUICK = [
    *SMALL,
    "--training-starts",
    "50",
    "--num-demos",
    "1",
    "--eval-episodes",
    "1",
    "--eval-every",
    "0",
    "--log-every",
    "100",
]


# ---------------------------------------------------------------------- the protocol on a fake Ray
class FakeRef:
    def __init__(self, value=None, error=None):
        self.value, self.error, self.lost = value, error, False


class FakeRay:
    class exceptions:  # noqa: N801 - mirrors ray.exceptions
        class RayActorError(Exception):
            pass

        class RayTaskError(Exception):
            pass

    def __init__(self):
        self.killed = []

    def put(self, value):
        return FakeRef(value)

    def wait(self, refs, num_returns, timeout):
        return [r for r in refs if not r.lost], None

    def get(self, ref):
        if ref.error:
            raise ref.error
        return ref.value

    def kill(self, handle, no_restart=True):
        self.killed.append(handle)

    def get_actor(self, name, namespace=None):
        raise ValueError(f"no actor {name}")  # killed actors are gone at once


class FakeActor:
    """Answers polls like `ActorProcess` from a list of prepared chunks; `drop_next` loses one answer."""

    def __init__(self, incarnation, chunks, ray):
        self.incarnation, self.chunks, self.ray = incarnation, list(chunks), ray
        self.polls, self.drop_next, self.dead = [], False, False
        self.poll = self  # handle.poll.remote(...)

    def remote(self, received, durable, weights=None, version=-1):
        self.polls.append((received, durable))
        if self.dead:
            return FakeRef(error=FakeRay.exceptions.RayActorError("dead"))
        self.chunks = [c for c in self.chunks if c["seq"] > durable]
        answer = {
            "chunks": [c for c in self.chunks if c["seq"] > received],
            "incarnation": self.incarnation,
            "pid": 1,
            "steps": 0,
            "idle_s": 0.0,
            "version": version,
            "error": None,
        }
        ref = FakeRef(answer)
        if self.drop_next:
            self.drop_next = False
            ref.lost = True  # never arrives
        return ref


def episode_chunks(first_seq: int, episodes: int, steps: int = 3, chunk: int = 2) -> list[dict]:
    """Chunks of `episodes` episodes of `steps` steps, at most `chunk` steps each (the actor's rule)."""
    chunks, seq = [], first_seq
    for e in range(episodes):
        messages, versions = [("start", {"e": e})], []
        for i in range(steps):
            messages.append(("step", {"e": e, "i": i}, {}))
            versions.append(0)
            last = i == steps - 1
            if last:
                messages.append(("end", {"episode": e}))
            if last or len(versions) == chunk:
                chunks.append({"seq": seq, "messages": messages, "versions": versions})
                seq, messages, versions = seq + 1, [], []
    return chunks


@pytest.fixture
def fake_ray(monkeypatch):
    ray = FakeRay()
    monkeypatch.setattr(distributed, "require_ray", lambda: ray)
    return ray


def _pool(fake_ray, actors: dict, deadline=30.0, names=None):
    def make_actor(index, incarnation, weights_ref, version, name):
        actor = actors[index].pop(0)
        actor.incarnation = actor.incarnation or incarnation
        return actor

    return ActorPool(len(actors), make_actor, deadline=deadline, names=names, poll_interval=0.0)


def test_pool_files_whole_episodes_once_even_when_an_answer_is_lost(fake_ray):
    actor = FakeActor(None, episode_chunks(0, 3), fake_ray)
    pool = _pool(fake_ray, {0: [actor]})
    pool.start({}, 0)
    actor.drop_next = True
    assert pool.collect() == []  # the answer is lost in transit
    pool.slots[0].pending = None  # as after its deadline-free retry: poll again with the same `received`
    episodes = pool.collect()
    assert [e.summary["episode"] for e in episodes] == [0, 1, 2]
    assert all(e.steps == 3 and e.messages[0][0] == "start" for e in episodes)
    assert actor.polls == [(-1, -1), (-1, -1)]  # resent from scratch, nothing freed yet
    assert pool.collect() == [] and pool.counts["duplicate_chunks"] == 0


def test_pool_drops_a_dead_actors_partial_episode_and_counts_it(fake_ray):
    first = FakeActor(None, episode_chunks(0, 2, steps=4)[:3], fake_ray)  # episode 0 (2 chunks), half of 1
    second = FakeActor(None, episode_chunks(0, 1), fake_ray)
    pool = _pool(fake_ray, {0: [first, second]})
    pool.start({}, 0)
    assert [e.summary["episode"] for e in pool.collect()] == [0]
    assert len(pool.slots[0].versions) == 2  # staged, not filed
    first.dead = True
    assert pool.collect() == []
    assert pool.counts["restarts"] == 1 and pool.counts["dropped_episodes"] == 1
    assert pool.counts["dropped_transitions"] == 2 and "died" in pool.history[0]["reason"]
    episodes = pool.collect()  # the replacement starts at seq 0 of its own
    assert [e.steps for e in episodes] == [3]


def test_pool_keeps_no_view_of_rays_object_store_past_the_poll(fake_ray):
    """`ray.get` gives arrays as read-only views of Ray's shared-memory store; the release of one after the raylet
    died ends the process (exit 1) before the node check can name the cause, so the pool files copies: every view
    is released inside the poll (distributed.owned)."""
    store = np.arange(12, dtype=np.float32)
    store.flags.writeable = False
    chunks = episode_chunks(0, 2, steps=4)[:3]  # episode 0 whole, half of episode 1 (staged)
    for chunk in chunks:
        chunk["messages"] = [
            (m[0], {**m[1], "obs": store[m[1]["i"] : m[1]["i"] + 4]}, m[2]) if m[0] == "step" else m
            for m in chunk["messages"]
        ]
    pool = _pool(fake_ray, {0: [FakeActor(None, chunks, fake_ray)]})
    pool.start({}, 0)
    (episode,) = pool.collect()
    kept = [m[1]["obs"] for m in (*episode.messages, *pool.slots[0].staging) if m[0] == "step"]
    assert len(kept) == 6 and [float(a[0]) for a in kept] == [0, 1, 2, 3, 0, 1]
    assert not any(np.shares_memory(a, store) for a in kept)


def _one_actor_pool_with_a_node(fake_ray) -> tuple[ActorPool, FakeActor, dict]:
    """A started pool of one actor with two episodes to send, and its node check: set cause["now"] to fail it."""
    actor = FakeActor(None, episode_chunks(0, 2), fake_ray)
    cause = {"now": None}

    def make_actor(index, incarnation, weights_ref, version, name):
        actor.incarnation = incarnation
        return actor

    pool = ActorPool(1, make_actor, poll_interval=0.0, node_check=lambda: cause["now"])
    pool.start({}, 0)
    return pool, actor, cause


def test_pool_stops_on_a_dead_ray_node_without_another_ray_call(fake_ray):
    pool, actor, cause = _one_actor_pool_with_a_node(fake_ray)
    assert len(pool.collect()) == 2
    polls = len(actor.polls)
    cause["now"] = "Ray's raylet (pid 7) exited"
    with pytest.raises(RayNodeDiedError, match="raylet .pid 7. exited"):
        pool.collect()
    with pytest.raises(RayNodeDiedError):
        pool.publish({}, 5)  # no ray.put either
    pool.shutdown()
    assert len(actor.polls) == polls and fake_ray.killed == []  # nothing was asked of Ray after the failure


@pytest.mark.parametrize("failure", ["actor_error", "wait_raises"])
def test_a_node_that_goes_during_a_ray_call_is_named_as_the_cause_not_the_actor(fake_ray, failure):
    """The raylet can die after `check_node` passed and before the poll's answers arrive: the call's error
    (an actor "died", or Ray's own exception) is blamed on the node, and no actor is replaced for it."""
    pool, _, cause = _one_actor_pool_with_a_node(fake_ray)
    assert len(pool.collect()) == 2
    wait = fake_ray.wait

    def wait_as_the_node_dies(refs, num_returns, timeout):
        cause["now"] = "Ray's raylet (pid 9) exited"
        if failure == "wait_raises":
            raise RuntimeError("the raylet's socket closed")
        for ref in refs:  # the poll was sent: its answer is the actor's death
            ref.error = FakeRay.exceptions.RayActorError("the actor died with its raylet")
        return wait(refs, num_returns, timeout)

    fake_ray.wait = wait_as_the_node_dies
    with pytest.raises(RayNodeDiedError, match="raylet .pid 9. exited"):
        pool.collect()
    assert pool.counts["restarts"] == 0 and fake_ray.killed == [] and pool.history == []
    with pytest.raises(RayNodeDiedError):  # and it stays failed: no further Ray call
        pool.publish({}, 5)


def test_process_alive_tells_a_running_process_from_an_exited_one():
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    assert distributed.process_alive(os.getpid())
    child.wait()
    assert not distributed.process_alive(child.pid)


def test_pool_replaces_a_hung_actor_after_the_deadline_and_gives_up_after_repeated_failures(fake_ray):
    hung = [FakeActor(None, [], fake_ray) for _ in range(3)]
    for a in hung:
        a.drop_next = True
    pool = _pool(fake_ray, {0: hung}, deadline=0.01, names=None)
    pool.max_failures, pool.start_timeout = 1, 0.01
    pool.start({}, 0)
    pool.collect()
    time.sleep(0.02)
    pool.collect()
    assert pool.counts["restarts"] == 1 and "not started within" in pool.history[0]["reason"]
    pool.collect()  # the replacement's first poll, unanswered too
    time.sleep(0.02)
    with pytest.raises(ActorFailedError, match="actor 0 failed 2 times in a row"):
        pool.collect()


def test_pool_reconnects_to_a_surviving_actor_and_gets_what_the_checkpoint_lacks(fake_ray):
    actor = FakeActor(None, episode_chunks(0, 3), fake_ray)  # 2 chunks per episode
    pool = _pool(fake_ray, {0: [actor]}, names=lambda i: f"a{i}")
    pool.start({}, 0)
    assert len(pool.collect()) == 3
    saved = pool.state_dict()
    saved["slots"][0]["durable"] = 1  # the last checkpoint was taken after episode 0
    # a restarted learner: the named actor is still there, holding everything after seq 1
    again = _pool(fake_ray, {0: [actor]}, names=lambda i: f"a{i}")
    again.start({}, 0, saved)
    assert [e.summary["episode"] for e in again.collect()] == [1, 2]
    assert again.counts["reconnected"] == 1 and again.counts["duplicate_chunks"] == 2
    # an actor under the name that is not the checkpoint's is replaced, not trusted
    stranger = FakeActor("someone-else", episode_chunks(0, 1), fake_ray)
    third = _pool(fake_ray, {0: [stranger, FakeActor(None, [], fake_ray)]}, names=lambda i: f"a{i}")
    third.start({}, 0, saved)
    assert third.collect() == [] and "no checkpoint" in third.history[0]["reason"]


# ---------------------------------------------------------------------- real runs on local Ray (the dev extra has it)


def _start(out: Path, *extra: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "trainers.harc", "--out", str(out), "--actors", "2", *QUICK, *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=Path.cwd())


def _wait_for(out: Path, pred, proc: subprocess.Popen, timeout: float = 180) -> dict:
    end = time.time() + timeout
    while time.time() < end:
        try:
            status = json.loads((out / "actors.json").read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            status = None
        if status and pred(status):
            return status
        if proc.poll() is not None:
            pytest.fail(f"the run ended early: {proc.communicate()[1][-2000:]}")
        time.sleep(0.2)
    proc.kill()
    pytest.fail("timed out waiting for the actors")


def _consistent(out: Path) -> dict:
    """Every filed transition is in the policy buffer once, and every logged episode was filed whole."""
    result = json.loads((out / "eval.json").read_text())
    buf = out / checkpoint.load(out / "checkpoint.pt")["buffers"]["policy"]  # the previous one's is kept too
    episodes = [r for r in read_jsonl(out / "metrics.jsonl") if r["kind"] == "episode"]
    assert len(ReplayBuffer.load(buf)) == result["env_steps"] == sum(e["episode_steps"] for e in episodes)
    assert {e["actor"] for e in episodes} == {0, 1}
    return result


@pytest.mark.ray
def test_two_actors_run_to_the_end_with_consistent_counts(tmp_path):
    proc = _start(tmp_path / "run", "--steps", "400")
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-3000:]
    result = _consistent(tmp_path / "run")
    assert result["env_steps"] >= 400 and result["actors"]["restarts"] == 0
    learner = [r for r in read_jsonl(tmp_path / "run" / "metrics.jsonl") if r["kind"] == "learner"]
    assert learner and all(r["actors/updates_per_env_step"] <= 1.0 for r in learner)


@pytest.mark.ray
@pytest.mark.parametrize("fault", ["kill9", "hang"])
def test_a_killed_or_hung_actor_is_replaced_and_training_goes_on(tmp_path, fault):
    out = tmp_path / "run"
    # paced (50 steps/s each), so the run outlives the 3 s deadline on an idle machine too
    proc = _start(out, "--steps", "1500", "--actor-deadline", "3", "--actor-rate", "50")
    status = _wait_for(out, lambda s: s["env_step"] > 150 and all(a["pid"] for a in s["per_actor"]), proc)
    victim = status["per_actor"][0]["pid"]
    os.kill(victim, signal.SIGKILL if fault == "kill9" else signal.SIGSTOP)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-3000:]
    result = _consistent(out)
    counts = result["actors"]
    assert counts["restarts"] >= 1 and counts["dropped_episodes"] >= 1
    reason = counts["events"][0]["reason"]
    assert ("died" in reason) if fault == "kill9" else ("no answer" in reason or "no env step" in reason)
    assert counts["events"][0]["pid"] == victim and counts["per_actor"][0]["pid"] != victim
    restarts = [r for r in read_jsonl(out / "metrics.jsonl") if r["kind"] == "actor_restart"]
    assert restarts and restarts[0]["actor"] == 0
    assert f"actor 0 (pid {victim}) " in err and "; replaced by a new one" in err  # said in the trainer's words


def _children_named(parent: int, name: str) -> list[int]:
    """Processes whose parent is `parent` and whose command line names `name` (Linux /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == parent and name in cmdline:
            found.append(int(entry.name))
    return found


@pytest.mark.ray
def test_when_ray_itself_fails_the_run_says_so_writes_a_checkpoint_and_resumes(tmp_path):
    """A Ray system process killed (the raylet, not an actor): one line naming the cause, a checkpoint
    of the step it stopped at (none was due: --checkpoint-every is beyond the budget), and --resume goes on."""
    out = tmp_path / "run"
    proc = _start(out, "--steps", "1200", "--checkpoint-every", "100000")
    _wait_for(out, lambda s: s["env_step"] > 150, proc)
    raylets = _children_named(proc.pid, "raylet")
    assert len(raylets) == 1, raylets
    os.kill(raylets[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 1, err[-3000:]
    lines = [line for line in err.splitlines() if "Ray failed" in line]
    assert len(lines) == 1, err[-3000:]
    assert f"raylet (pid {raylets[0]}) exited" in lines[0] and "--resume" in lines[0], lines[0]
    step = checkpoint.load(out / "checkpoint.pt")["env_step"]
    assert 150 < step < 1200 and f"checkpoint of env step {step} written" in lines[0]
    assert read_jsonl(out / "metrics.jsonl")[-1]["kind"] == "error"
    again = _start(out, "--resume", "--steps", "1200")
    _, err = again.communicate(timeout=300)
    assert again.returncode == 0, err[-3000:]
    assert _consistent(out)["env_steps"] >= 1200  # whole episodes: the last one may end past the budget


@pytest.mark.ray
def test_a_stopped_learner_resumes_and_new_actors_join(tmp_path):
    out = tmp_path / "run"
    proc = _start(out, "--steps", "1500", "--checkpoint-every", "200")
    _wait_for(out, lambda s: s["env_step"] > 450, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err[-3000:]
    stopped = read_jsonl(out / "metrics.jsonl")[-1]
    assert stopped["kind"] == "interrupted"
    again = _start(out, "--resume", "--steps", "1500")
    _, err = again.communicate(timeout=300)
    assert again.returncode == 0, err[-3000:]
    result = _consistent(out)
    assert result["env_steps"] >= 1500
    steps = [r["step"] for r in read_jsonl(out / "metrics.jsonl") if r["kind"] == "episode"]
    assert steps == sorted(steps)


def test_actors_without_ray_say_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(SystemExit, match=r'pip install "harc-marl\[ray\]"'):
        distributed.require_ray()


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--actor-resources", "sim"], "--actor-resources must be a JSON object"),
        (["--actor-resources", '{"sim": -1}'], "positive numbers"),
        (["--ray-address", "auto"], "need actors >= 1"),
        (["--actors", "-1"], "actors must be >= 0"),
        (["--actors", "1", "--actor-deadline", "0"], "--actor-deadline must be > 0"),
    ],
)
def test_bad_actor_settings_are_one_clear_error(tmp_path, flags, message, capsys):
    from trainers import harc as harc_cli

    with pytest.raises(SystemExit) as stop:
        harc_cli.main(["--out", str(tmp_path / "r"), *QUICK, *flags])
    assert message in str(stop.value) + capsys.readouterr().err
    assert not (tmp_path / "r").exists()
