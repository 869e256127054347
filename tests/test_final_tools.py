"""The final comparison's run tools (docs/results/final200/tools): what a worker takes from the plan, in
which order, what it skips, and the command a run gets. Shell only: nothing trains (DRY_RUN, echo)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

TOOLS = Path(__file__).resolve().parents[1] / "docs" / "results" / "final200" / "tools"


def _bash(script: str, *args: str, tools: Path = TOOLS, **env: str) -> subprocess.CompletedProcess:
    """bash TOOLS/SCRIPT ARGS with `env` added to this process's environment."""
    return subprocess.run(
        ["bash", str(tools / script), *args],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        timeout=60,
    )


def _taken(res: subprocess.CompletedProcess) -> list[str]:
    """The runs a worker took, in order, from its log lines (`worker PID: RUN`, less the `exited` ones)."""
    return [line.split(": ", 1)[1] for line in res.stdout.splitlines() if "exited" not in line]


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], capture_output=True, text=True, check=True).stdout.strip()


# a pid no process can have (above the kernel's largest): a killed worker's, never reused by another process
_DEAD_PID = str(int(Path("/proc/sys/kernel/pid_max").read_text()) + 1)


def test_run_plan_takes_unfinished_lines_in_order_and_skips_finished_ones(tmp_path):
    final, screen = tmp_path / "final", tmp_path / "screen"
    done = final / "banana_pnp_v0" / "banana_pnp_v0" / "harc" / "s200"
    done.mkdir(parents=True)
    (done / "eval.json").write_text("{}")
    screened = screen / "screen_tennis" / "j_data" / "tennis_ball_pnp_v0" / "harc_joint" / "s0"
    screened.mkdir(parents=True)
    (screened / "eval.json").write_text("{}")
    started = screen / "screen_tennis" / "j_paper" / "tennis_ball_pnp_v0" / "harc_joint" / "s0"
    started.mkdir(parents=True)  # a run going on (no eval.json): taken again, to resume
    plan = tmp_path / "plan.txt"
    plan.write_text(
        "# a comment\n"
        "banana_pnp_v0 harc 200\n"
        "banana_pnp_v0 hilserl 200\n"
        "banana_pnp_v0 hilserl 200 pub\n"
        "screen screen_tennis j_data 0 20000 tennis_ball_pnp_v0\n"
        "screen screen_tennis j_paper 0 20000 tennis_ball_pnp_v0\n"
    )
    res = _bash("run_plan.sh", str(plan), DRY_RUN="1", FINAL_OUT=str(final), SCREEN_ROOT=str(screen), FINAL_WT="/x")
    assert res.returncode == 0, res.stderr
    taken = _taken(res)
    assert taken == [
        "banana_pnp_v0 hilserl s200",
        "banana_pnp_v0-published hilserl s200",
        "screen screen_tennis j_paper s0 20000 tennis_ball_pnp_v0",
    ]
    assert not list((final / ".claims").iterdir())  # every claim given back


def test_run_plan_runs_a_screening_line_with_a_commit_from_a_worktree_pinned_there(tmp_path):
    plan = tmp_path / "plan.txt"
    plan.write_text(
        "screen screen_pot p_default 0 60000 pot_reset_v0\nscreen screen_pot p_gpen 0 60000 pot_reset_v0 abc1234\n"
    )
    env = dict(DRY_RUN="1", FINAL_OUT=str(tmp_path / "f"), SCREEN_ROOT=str(tmp_path / "s"), FINAL_WT="/x")
    res = _bash("run_plan.sh", str(plan), PLAN_WT_ROOT=str(tmp_path / "wts"), **env)
    assert res.returncode == 0, res.stderr
    taken = _taken(res)
    assert taken == [
        "screen screen_pot p_default s0 60000 pot_reset_v0",
        f"screen screen_pot p_gpen s0 60000 pot_reset_v0 at abc1234 ({tmp_path / 'wts' / 'wt_abc1234'})",
    ]
    # not a dry run: a commit this repository lacks gives no worktree, and the line is left, its claim given back
    plan.write_text("screen screen_pot p_gpen 0 60000 pot_reset_v0 0000000000000000000000000000000000000000\n")
    env.pop("DRY_RUN")
    res = _bash("run_plan.sh", str(plan), PLAN_WT_ROOT=str(tmp_path / "wts"), **env)
    assert res.returncode == 0, res.stderr
    assert "no worktree at 0000000000000000000000000000000000000000" in res.stdout
    assert not list((tmp_path / "f" / ".claims").iterdir())


def test_run_plan_takes_over_a_dead_workers_worktree_claim_and_remakes_a_pruned_worktree(tmp_path):
    repo = _git("-C", str(TOOLS), "rev-parse", "--show-toplevel")
    head = _git("-C", repo, "rev-parse", "HEAD")
    wt = tmp_path / "wts" / f"wt_{head}"
    # a worktree registered at HEAD whose folder was deleted by hand: `worktree add` alone refuses its path
    _git("-C", repo, "worktree", "add", "--detach", str(wt), head)
    try:
        subprocess.run(["rm", "-rf", str(wt)], check=True)
        claims = tmp_path / "f" / ".claims"
        (claims / f"WT.{head}").mkdir(parents=True)
        (claims / f"WT.{head}" / "pid").write_text(_DEAD_PID)  # a killed worker's claim of the worktree
        plan = tmp_path / "plan.txt"
        plan.write_text(f"screen screen_pot p_gpen 0 60000 pot_reset_v0 {head}\n")
        res = _bash(
            "run_plan.sh",
            str(plan),
            PLAN_WT_ROOT=str(tmp_path / "wts"),
            FINAL_OUT=str(tmp_path / "f"),
            SCREEN_ROOT=str(tmp_path / "s"),
            FINAL_WT="/x",
            FINAL_PY="echo",
        )  # echo: nothing trains
        assert res.returncode == 0, res.stderr
        assert f"screen screen_pot p_gpen s0 60000 pot_reset_v0 at {head} ({wt})" in res.stdout
        assert "--variants p_gpen --tasks pot_reset_v0 --seeds 0 --steps 60000" in res.stdout
        assert (wt / "benchmarks" / "screen_harc.py").is_file()
        assert not list(claims.iterdir())
    finally:
        subprocess.run(["git", "-C", repo, "worktree", "remove", "--force", str(wt)], capture_output=True)
        subprocess.run(["git", "-C", repo, "worktree", "prune"], capture_output=True)


def test_run_plan_does_not_wait_on_a_dead_workers_claim_of_the_same_demo_set(tmp_path):
    final = tmp_path / "final"
    # claims a killed worker left: one of the final run's part and seed, one of the screening run's folder,
    # task and seed, neither with its demo set or metrics (a live worker's would make the run wait for them)
    for name in ("banana_pnp_v0.harc.200", "S.screen_pot.pot_reset_v0.p_default.0"):
        (final / ".claims" / name).mkdir(parents=True)
        (final / ".claims" / name / "pid").write_text(_DEAD_PID)
    plan = tmp_path / "plan.txt"
    plan.write_text("banana_pnp_v0 hilserl 200\nscreen screen_pot p_gpen 0 60000 pot_reset_v0\n")
    res = _bash(
        "run_plan.sh", str(plan), DRY_RUN="1", FINAL_OUT=str(final), SCREEN_ROOT=str(tmp_path / "s"), FINAL_WT="/x"
    )
    assert res.returncode == 0, res.stderr
    taken = _taken(res)
    assert taken == ["banana_pnp_v0 hilserl s200", "screen screen_pot p_gpen s0 60000 pot_reset_v0"]


def test_run_plan_leaves_a_run_a_live_worker_holds(tmp_path):
    final = tmp_path / "final"
    claim = final / ".claims" / "banana_pnp_v0.harc.200"
    claim.mkdir(parents=True)
    (claim / "pid").write_text(str(os.getpid()))  # this test's process: alive
    plan = tmp_path / "plan.txt"
    plan.write_text("banana_pnp_v0 harc 200\nbanana_pnp_v0 harc 201\n")
    res = _bash("run_plan.sh", str(plan), DRY_RUN="1", FINAL_OUT=str(final), SCREEN_ROOT=str(tmp_path / "s"))
    assert res.returncode == 0, res.stderr
    assert "banana_pnp_v0 harc s200" not in res.stdout
    assert "banana_pnp_v0 harc s201" in res.stdout
    assert claim.exists()  # the other worker's claim stays


def test_run_plan_takes_a_claim_whose_pid_was_never_written_once_it_is_a_minute_old(tmp_path):
    final = tmp_path / "final"
    # a worker killed between the claim's mkdir and its pid's echo: no pid; a fresh one is another worker's
    # claim in the making, left alone
    stale, fresh = final / ".claims" / "banana_pnp_v0.harc.200", final / ".claims" / "banana_pnp_v0.harc.201"
    for claim in (stale, fresh):
        claim.mkdir(parents=True)
    old = time.time() - 120
    os.utime(stale, (old, old))
    plan = tmp_path / "plan.txt"
    plan.write_text("banana_pnp_v0 harc 200\nbanana_pnp_v0 harc 201\n")
    res = _bash("run_plan.sh", str(plan), DRY_RUN="1", FINAL_OUT=str(final), SCREEN_ROOT=str(tmp_path / "s"))
    assert res.returncode == 0, res.stderr
    assert _taken(res) == ["banana_pnp_v0 harc s200"]
    assert fresh.exists() and not (fresh / "pid").exists()  # the other worker's claim stays as it was


def test_run_plan_stops_at_a_closed_gate_and_goes_past_an_open_one(tmp_path):
    # the lines below a gate wait on a decision over the runs above it: none of them starts until its file is
    # there, not even one that could run now
    plan = tmp_path / "plan.txt"
    plan.write_text(
        "banana_pnp_v0 harc 200\n"
        "gate pot_verdict\n"
        "screen screen_tennis p_default 0 20000 tennis_ball_pnp_v0\n"
        "gate block_operator\n"
        "block_relocation_v0 harc 200\n"
    )
    gates = tmp_path / "gates"
    env = dict(DRY_RUN="1", FINAL_OUT=str(tmp_path / "f"), SCREEN_ROOT=str(tmp_path / "s"), FINAL_WT="/x")
    res = _bash("run_plan.sh", str(plan), GATES=str(gates), **env)
    assert res.returncode == 0, res.stderr
    assert _taken(res) == [
        "banana_pnp_v0 harc s200",
        f"stopping at gate pot_verdict (closed until {gates}/pot_verdict holds its decision)",
    ]
    gates.mkdir()
    (gates / "pot_verdict").write_text("p_gpen: no change\n")
    res = _bash("run_plan.sh", str(plan), GATES=str(gates), **env)
    assert _taken(res)[1:] == [
        "screen screen_tennis p_default s0 20000 tennis_ball_pnp_v0",
        f"stopping at gate block_operator (closed until {gates}/block_operator holds its decision)",
    ]
    assert not list((tmp_path / "f" / ".claims").iterdir())  # a stop leaves no claim behind


def test_run_final_command_carries_the_budget_and_the_rule(tmp_path):
    res = _bash(
        "run_final.sh",
        "block_relocation_v0",
        "hilserl",
        "201",
        "block_relocation_v0-published",
        "--ensemble-size",
        "2",
        FINAL_WT=str(tmp_path),
        FINAL_PY="/bin/echo",
        FINAL_OUT="/o",
    )
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == [
        *"benchmarks/compare_hilserl.py --tasks block_relocation_v0 --methods hilserl --seeds 1".split(),
        *"--first-seed 201 --steps 100000 --eval-every 5000 --eval-episodes 20 --obs state --jobs 1".split(),
        *"--out /o/block_relocation_v0-published -- --stop-at 0.9 --ensemble-size 2".split(),
    ]
    bad = _bash("run_final.sh", "no_such_v0", "harc", "1", FINAL_WT=str(tmp_path), FINAL_PY="/bin/echo")
    assert bad.returncode == 2 and "unknown task no_such_v0" in bad.stderr


def _save(src: Path, dst: Path) -> subprocess.CompletedProcess:
    """save_runs.sh SRC DST, reading checkpoints with this interpreter."""
    return _bash(
        "save_runs.sh", str(src), str(dst), tools=TOOLS.parents[1] / "screen_pipeline" / "tools", SAVE_PY=sys.executable
    )


def test_save_runs_keeps_the_buffers_the_checkpoint_names_beside_a_run_still_saving(tmp_path):
    import torch

    run = tmp_path / "src" / "banana_pnp_v0" / "harc" / "s200"
    run.mkdir(parents=True)
    (run / "config.json").write_text("{}")
    (run / "metrics.jsonl").write_text('{"kind": "episode", "step": 10}\n')
    torch.save(
        {"buffers": {"demo": "demo_buffer_000005000.npz", "policy": "policy_buffer_000005000.npz"}},
        run / "checkpoint.pt",
    )
    for step in ("000000100", "000005000", "000010000"):  # the previous save's, the checkpoint's, the next one's
        for kind in ("demo", "policy"):
            (run / f"{kind}_buffer_{step}.npz").write_text(step)
    dst = tmp_path / "dst"
    res = _save(tmp_path / "src", dst)
    assert res.returncode == 0, res.stderr
    saved = dst / "banana_pnp_v0" / "harc" / "s200"
    assert sorted(p.name for p in saved.iterdir()) == [
        "checkpoint.pt",
        "config.json",
        "demo_buffer_000005000.npz",
        "metrics.jsonl",
        "policy_buffer_000005000.npz",
    ]
    (run / "policy_buffer_000005000.npz").unlink()  # a checkpoint without its buffers is an error, not a save
    res = _save(tmp_path / "src", dst)
    assert res.returncode != 0


def _session_tree(tmp_path: Path) -> tuple[Path, dict]:
    """A copy of the tools in a tree of their own (so that the machine's own workers are not theirs), with a
    committed run to restore, a plan that stops at a gate, and a pinned interpreter and worktree already there."""
    results = tmp_path / "repo" / "docs" / "results"
    shutil.copytree(TOOLS, results / "final200" / "tools")
    shutil.copytree(TOOLS.parents[1] / "screen_pipeline" / "tools", results / "screen_pipeline" / "tools")
    (results / "final200" / "plan.txt").write_text("gate closed\nbanana_pnp_v0 harc 200\n")
    committed = results / "final200" / "banana_pnp_v0" / "runs" / "banana_pnp_v0" / "harc" / "s200"
    committed.mkdir(parents=True)
    (committed / "metrics.jsonl").write_text("committed\n")
    (tmp_path / "venv" / "bin").mkdir(parents=True)
    (tmp_path / "venv" / "bin" / "python").write_text("#!/bin/sh\n")
    (tmp_path / "venv" / "bin" / "python").chmod(0o755)
    (tmp_path / "wt").mkdir()
    env = {
        "FINAL_OUT": str(tmp_path / "out"),
        "SCREEN_ROOT": str(tmp_path / "screen"),
        "FINAL_WT": str(tmp_path / "wt"),
        "FINAL_VENV": str(tmp_path / "venv"),
        "LOGS": str(tmp_path / "logs"),
        "WORKER_GAP": "0",
    }
    return results / "final200" / "tools", env


def _start(tools: Path, env: dict, *args: str, **extra: str) -> subprocess.CompletedProcess:
    return _bash("start_session.sh", *args, tools=tools, **env, **extra)


def test_start_session_restores_keeps_newer_files_and_starts_two_workers(tmp_path):
    tools, env = _session_tree(tmp_path)
    went_on = tmp_path / "out" / "banana_pnp_v0" / "banana_pnp_v0" / "harc" / "s200"
    went_on.mkdir(parents=True)
    (went_on / "metrics.jsonl").write_text("went on after the commit\n")
    res = _start(tools, env)
    assert res.returncode == 0, res.stderr
    assert (went_on / "metrics.jsonl").read_text() == "went on after the commit\n"  # the newer state is kept
    for i in (1, 2):  # each worker ran the plan and stopped at its gate (nice 19, in a session of its own)
        log = tmp_path / "logs" / f"worker{i}.log"
        for _ in range(300):  # up to 30 s on a busy machine
            if log.exists() and "stopping at gate closed" in log.read_text():
                break
            time.sleep(0.1)
        assert "stopping at gate closed" in log.read_text()
    empty = tmp_path / "out2"
    res = _start(tools, {**env, "FINAL_OUT": str(empty)})
    assert (empty / "banana_pnp_v0" / "banana_pnp_v0" / "harc" / "s200" / "metrics.jsonl").read_text() == "committed\n"


def test_start_session_records_the_sessions_base_once(tmp_path):
    """A plain start records HEAD (submission_size.sh's default BASE); a restart of the workers and a dry run
    later in the session leave the record as it is."""
    tools, env = _session_tree(tmp_path)
    repo = tmp_path / "repo"

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t", *args],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()

    git("init", "-q", "-b", "main")
    git("add", "-A")
    git("commit", "-q", "-m", "landed")
    start = git("rev-parse", "HEAD")
    assert _start(tools, env).returncode == 0
    record = repo / ".git" / "harc_session_base"
    assert record.read_text().strip() == start
    git("commit", "-q", "--allow-empty", "-m", "a session's commit")
    assert _start(tools, env, "--restart-workers").returncode == 0
    assert _start(tools, env, DRY_RUN="1").returncode == 0
    assert record.read_text().strip() == start


def test_start_session_leaves_live_workers_alone_and_new_ones_wait_for_runs_going(tmp_path):
    tools, env = _session_tree(tmp_path)
    # a run the last session left going (its command line as run_plan.sh starts it) and no worker
    run = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import time; time.sleep(60)",
            "benchmarks/screen_harc.py",
            "--out",
            f"{env['SCREEN_ROOT']}/x",
        ]
    )
    worker = None
    try:
        res = _start(tools, env, DRY_RUN="1")
        assert res.returncode == 0, res.stderr
        assert f"worker 1 after run {run.pid} ->" in res.stdout and "worker 2 -> " in res.stdout
        assert not (tmp_path / "out").exists()  # a dry run makes nothing
        worker = subprocess.Popen(  # a worker alive: waiting for that run before it takes a line
            ["bash", str(tools / "run_plan.sh")], env={**os.environ, **env, "WAIT_PID": str(run.pid)}
        )
        time.sleep(0.5)
        res = _start(tools, env, DRY_RUN="1")
        assert f"workers already going (pids {worker.pid}): left as they are" in res.stdout
        assert "worker 1" not in res.stdout
        res = _start(tools, env, "--restart-workers", DRY_RUN="1")
        assert f"stopping the workers {worker.pid}" in res.stdout and f"worker 1 after run {run.pid}" in res.stdout
        assert _start(tools, env, "--bogus").returncode == 2
    finally:
        for p in (run, worker):
            if p is not None:
                p.kill()
                p.wait()


def test_end_session_keep_running_saves_and_leaves_the_runs_going_at_nice_19(tmp_path):
    tools, env = _session_tree(tmp_path)
    run_dir = tmp_path / "out" / "banana_pnp_v0" / "banana_pnp_v0" / "harc" / "s201"
    run_dir.mkdir(parents=True)
    (run_dir / "config.json").write_text("{}")
    (run_dir / "metrics.jsonl").write_text('{"kind": "episode", "step": 10}\n')
    run = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import time; time.sleep(60)",
            "benchmarks/compare_hilserl.py",
            "--out",
            f"{env['FINAL_OUT']}/x",
        ]
    )
    try:
        res = _bash("end_session.sh", "--keep-running", tools=tools, **env, SAVE_PY=sys.executable)
        assert res.returncode == 0, res.stderr
        assert run.poll() is None  # still going
        assert os.getpriority(os.PRIO_PROCESS, run.pid) == 19
        saved = tools.parent / "banana_pnp_v0" / "runs" / "banana_pnp_v0" / "harc" / "s201" / "metrics.jsonl"
        assert saved.read_text() == '{"kind": "episode", "step": 10}\n'
        bad = _bash("end_session.sh", "--keep", tools=tools)
        assert bad.returncode == 2 and "unknown argument --keep" in bad.stderr
    finally:
        run.kill()
        run.wait()


def test_submission_size_weighs_commits_and_working_tree_against_the_limits(tmp_path):
    repo = tmp_path / "repo"
    tools = repo / "tools"
    tools.mkdir(parents=True)
    shutil.copy(TOOLS / "submission_size.sh", tools)

    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, check=True).stdout

    git("init", "-q", "-b", "trunk")
    git("add", "-A")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "landed")
    git("checkout", "-q", "-b", "main")  # as a session's checkout is laid: the reflog's first entry is the base
    base = git("rev-parse", "HEAD").strip()
    blob = os.urandom(300_000)  # incompressible, as a checkpoint is
    (repo / "checkpoint.pt").write_bytes(blob)
    git("add", "-A")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "a run saved")
    (repo / "checkpoint.pt").unlink()  # removed again, uncommitted: counted too (its old content is in the diff)
    (repo / "new.bin").write_bytes(blob[:100_000])  # untracked: counted as if committed
    index_before = (repo / ".git" / "index").read_bytes()

    def size(*args: str, **env: str) -> subprocess.CompletedProcess:
        return _bash("submission_size.sh", *args, tools=tools, **env)

    res = size()
    assert res.returncode == 0, res.stderr
    assert f"since {base[:7]} (2 commits, the working tree included)" in res.stdout
    diff_mib = float(res.stdout.split("diffs ")[1].split(" MiB")[0])
    # base85 of the blob added, removed, and the new file: at least 1.25 x (300 + 300 + 100) kB
    assert diff_mib * 1024 * 1024 >= 1.25 * 700_000
    assert (repo / ".git" / "index").read_bytes() == index_before  # nothing staged
    assert git("rev-list", "--count", "HEAD").strip() == "2"  # nothing committed
    over = size(DIFF_LIMIT=str(900_000))
    assert over.returncode == 1 and "above 90 % of a limit" in over.stderr
    assert size(base).returncode == 0
    record = repo / ".git" / "harc_session_base"  # start_session.sh's record of the session's start
    record.write_text(git("rev-parse", "HEAD"))  # a machine kept from the last session: its reflog says base
    assert "(1 commits" in size().stdout  # only the working tree since the record
    assert f"since {base[:7]} (2 commits" in size(base).stdout  # BASE given wins over the record
    git("checkout", "-q", "-b", "later", base)  # a branch made later: its own creation is its base
    (repo / "new.bin").unlink()
    assert "(0 commits" in size().stdout  # the record is no ancestor of this HEAD: not used
    record.unlink()
    git("checkout", "-q", "trunk")  # no such reflog entry: BASE must be given
    res = size()
    assert res.returncode == 2 and "no BASE" in res.stderr
