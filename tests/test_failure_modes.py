"""How an evaluation episode failed (harc_marl/runtime/outcomes.py, docs/design.md §5), and
benchmarks/failure_modes.py, which reads a run's episodes through the same trace."""

import copy
import math

import numpy as np
import pytest
import torch

import envs
from harc_marl.cli import load_script
from harc_marl.runtime.outcomes import CLOSE, STAY, EpisodeTrace
from harc_marl.runtime.rollout import run_episode
from harc_marl.runtime.trainer import load_run
from tests.agent_fixtures import SMALL_RUN_FLAGS
from trainers import harc as harc_cli
from trainers import hilserl as hilserl_cli

OPEN = 0


def failure_of(steps, success=False, over_goal=0.0) -> tuple[str | None, EpisodeTrace]:
    """Feed (gripper command, stage) pairs after a reset at stage 0."""
    trace = EpisodeTrace()
    trace.start({"stage": 0.0, "over_goal": over_goal})
    for gripper, stage in steps:
        trace.step(gripper, {"stage": float(stage), "over_goal": over_goal})
    return trace.failure(success), trace


def test_each_failure_is_named_by_the_stage_and_the_gripper_command():
    assert failure_of([(STAY, 0), (OPEN, 0)])[0] == "never_closed"
    assert failure_of([(CLOSE, 0), (STAY, 0)])[0] == "closed_without_grasp"
    failure, trace = failure_of([(STAY, 0), (CLOSE, 1), (STAY, 1)])
    assert failure == "held_to_the_end" and trace.first_grasp == 2 and trace.max_stage == 1
    failure, trace = failure_of([(CLOSE, 1), (STAY, 1), (OPEN, 0), (STAY, 0)])
    assert failure == "opened_off_the_goal" and trace.loss == ("opened", 0.0, 2)  # the last held state
    assert failure_of([(CLOSE, 1), (OPEN, 0)], over_goal=1.0)[0] == "let_go_over_the_goal"
    assert failure_of([(CLOSE, 1), (STAY, 0)])[0] == "slipped"  # lost while commanded closed
    assert failure_of([(CLOSE, 1), (OPEN, 2), (STAY, 0)])[0] == "let_go_over_the_goal"  # placed, then knocked off
    assert failure_of([(CLOSE, 1), (STAY, 0), (CLOSE, 1), (OPEN, 0)])[0] == "opened_off_the_goal"  # the last loss
    assert failure_of([(CLOSE, 1), (STAY, 0), (CLOSE, 1)])[0] == "held_to_the_end"  # grasped again
    assert failure_of([(CLOSE, 1), (OPEN, 2), (CLOSE, 3), (STAY, 2)])[0] == "slipped"  # block's second cube
    assert failure_of([(CLOSE, 1), (OPEN, 0)], over_goal=math.nan)[0] == "opened_where_unknown"  # a real robot
    assert failure_of([(CLOSE, 1), (OPEN, 2)], success=True)[0] is None


def test_the_trace_reads_a_sim_episode():
    env = envs.make("tennis_ball_pnp_v0")
    for gripper, failure in ((OPEN, "never_closed"), (CLOSE, "closed_without_grasp")):  # the arm stays still
        trace = EpisodeTrace()
        info, _ = run_episode(
            env,
            lambda o, i, g=gripper: {"arm": np.zeros(6, np.float32), "gripper": np.int64(g)},
            seed=3,
            on_reset=lambda _o, info, t=trace: t.start(info),
            on_step=lambda _o, a, _r, _te, _tr, info, t=trace: t.step(a["gripper"], info),
        )
        assert trace.failure(info["is_success"] > 0.5) == failure
    expert = envs.make_expert(env)
    trace = EpisodeTrace()
    info, _ = run_episode(
        env,
        lambda o, i: expert.act(),
        seed=3,
        on_reset=lambda _o, info: (expert.reset(), trace.start(info)),
        on_step=lambda _o, a, _r, _te, _tr, info: trace.step(a["gripper"], info),
    )
    assert info["is_success"] > 0.5 and trace.failure(True) is None and trace.first_grasp > 0 and trace.loss is None
    env.close()


@pytest.mark.parametrize("task", ["tennis_ball_pnp_v0", "block_relocation_v0"])
def test_the_approach_measures_are_the_experts_own(task):
    """Where the scripted expert first commands close, `approach` finds the TCP within the expert's own
    tolerances of the grasp pose; at the reset it is far from it."""
    modes = load_script("benchmarks/failure_modes.py")
    env = envs.make(task)
    expert = envs.make_expert(env)
    env.reset(seed=5)
    expert.reset()
    start = modes.approach(env)
    assert start["reach"] > 0.05
    for _ in range(150):
        action = expert.act()
        if int(action["gripper"]) == CLOSE:
            break
        env.step(action)
    else:
        pytest.fail("the expert never closed")
    at = modes.approach(env)
    assert at["off_xy"] <= expert.align_tol and at["above"] <= expert.grasp_tol
    assert math.radians(at["turn_deg"]) <= expert.yaw_tol and at["reach"] < start["reach"]
    env.close()


def test_failure_modes_reads_a_run_and_counts_every_episode(tmp_path, capsys):
    modes = load_script("benchmarks/failure_modes.py")
    run = tmp_path / "run"
    flags = ["--steps", "40", "--num-demos", "1", "--eval-every", "0", "--eval-episodes", "1"]
    harc_cli.main(["--out", str(run), *SMALL_RUN_FLAGS, *flags, "--training-starts", "20"])
    result = modes.main([str(run), "--episodes", "2"])
    assert sum(result["counts"].values()) == 2
    for row in result["rows"]:  # every episode without a grasp says how close the arm came
        assert (row["outcome"] in modes.NO_GRASP) == ("closest" in row)
        assert ("at_close" in row) <= (row["outcome"] == "closed_without_grasp")
    assert set(result["counts"]) <= {"success", *modes.FAILURES}
    assert "outcome" in capsys.readouterr().out
    env = envs.make("tennis_ball_pnp_v0")
    obs, _ = env.reset(seed=0)
    choice = modes.gripper_choice(load_run(run).core, obs)
    assert np.isfinite(choice["open_minus_stay"]) and 0.0 <= choice["p_open"] <= 1.0
    assert np.isfinite(choice["grasp_open_minus_stay"])  # the default's per-agent critic has a grasp head
    modes.main([str(run), "--episodes", "1", "--values"])
    from trainers import evaluate as evaluate_cli

    ev = evaluate_cli.main(["--run", str(run), "--episodes", "2"])  # the trainer's evaluation counts the same
    assert sum(v for k, v in ev.items() if k.startswith("failure/")) == 2 - ev["outcome/success"]
    env.close()


@pytest.mark.parametrize("cli", [harc_cli, hilserl_cli])
def test_arm_values_reads_each_head_at_the_reset_states(tmp_path, capsys, cli):
    values = load_script("benchmarks/arm_values.py")
    run = tmp_path / "run"
    flags = ["--steps", "40", "--num-demos", "1", "--eval-every", "0", "--eval-episodes", "1"]
    cli.main(["--out", str(run), *SMALL_RUN_FLAGS, *flags, "--training-starts", "20"])
    rows = values.main([str(run), "--episodes", "2", "--random", "8"])
    heads = {"task", "grasp"} if cli is harc_cli else {"task"}
    assert len(rows) == 2 and heads <= set(rows[0])
    for row in rows:
        for head in heads:
            named = [row[head][a] for a in values.ACTIONS]
            assert np.all(np.isfinite(named)) and row[head]["spread"] >= 0
        policy_q = values.head_values(load_run(run).core.eval(), *_reset(run, row["episode"]))["task"][0]
        assert policy_q == pytest.approx(row["task"]["policy"], abs=1e-5)  # the same state, the same action
    assert "median spread" in capsys.readouterr().out


def _reset(run, seed):
    """The run's env at the reset state of `seed`, and the arm actor's mean action there (1, 6)."""
    from trainers.common import make_env

    loaded = load_run(run)
    env = make_env(loaded.cfg, for_eval=True)
    obs, _ = env.reset(seed=seed)
    core = loaded.core.eval()
    joint = {**obs["arm"], **obs["gripper"]}
    with torch.no_grad():
        feats = core.features({k: torch.as_tensor(np.asarray(joint[k])[None]) for k in core.spec.all_keys})
        own, _ = core.arm_actor.sample(feats.arm, deterministic=True)
    env.close()
    return obs, own


def test_release_costs_reads_what_followed_each_release_in_the_training_data(tmp_path, capsys):
    costs = load_script("benchmarks/release_costs.py")
    steps, ret = costs.what_followed(
        np.array([0.0, 0.0, 1.0, 0.0, 0.0]), np.array([False, False, True, False, True]), gamma=0.5
    )
    assert steps.tolist() == [2, 1, 0, 1, 0] and ret.tolist() == [0.25, 0.5, 1.0, 0.0, 0.0]
    from harc_marl.data.replay import ReplayBuffer

    ring = ReplayBuffer(4, {"x": ((1,), np.float32)})  # what it reads: the buffer's transitions, oldest first
    ring.start_episode({"x": np.zeros(1, np.float32)})
    fields = {"a_c": np.zeros(6, np.float32), "a_d": 1, "potential": 0.0, "next_potential": 0.0}
    fields.update(switch_penalty=0.0, terminated=False, truncated=False, intervened=False)
    for t in range(5):  # the ring wraps: the oldest of the four kept is the second step
        ring.add({"x": np.full(1, t + 1, np.float32)}, r_task=float(t), **fields)
    assert ring.transitions()["r_task"].tolist() == [1.0, 2.0, 3.0, 4.0]
    run = tmp_path / "run"
    flags = ["--steps", "60", "--num-demos", "1", "--eval-every", "0", "--eval-episodes", "1"]
    harc_cli.main(["--out", str(run), *SMALL_RUN_FLAGS, *flags, "--training-starts", "20"])
    rows = costs.main([str(run), "--bands", "0.0,0.1,1.0"])
    assert [r["band"] for r in rows] == [(0.0, 0.1), (0.1, 1.0)]
    buf = ReplayBuffer.load(sorted(run.glob("policy_buffer_*.npz"))[-1])
    policy_steps = int((~buf.data["intervened"][: len(buf)]).sum())
    assert sum(r[a]["steps"] for r in rows for a in ("open", "stay")) <= policy_steps
    assert "kept closed" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        costs.main([str(run), "--bands", "0.2,0.1"])


def test_release_costs_says_whether_the_operator_took_over_later_in_the_episode():
    costs = load_script("benchmarks/release_costs.py")
    intervened = np.array([False, False, True, False, False, False])
    ended = np.array([False, False, False, True, False, True])
    assert costs.operator_followed(intervened, ended).tolist() == [True, True, False, False, False, False]


def test_gripper_lag_agreement_reads_the_greedy_choices_against_the_critics():
    lag = load_script("benchmarks/gripper_lag.py")

    class Core:  # the temperature is all `agreement` reads of the core
        @staticmethod
        def alpha_d():
            return torch.tensor(0.01)

    values = torch.tensor(
        [[0.03, 0.0, -1.0], [-0.02, 0.0, -1.0], [0.0, 0.5, 0.0], [0.2, 0.0, 0.0]]
    )  # open, stay, close
    probs = torch.tensor([[0.9, 0.1, 0.0], [0.8, 0.2, 0.0], [0.1, 0.9, 0.0], [0.1, 0.9, 0.0]])
    closed = torch.tensor([True, True, False, True])
    out = lag.agreement(Core, probs, values, closed)
    assert out["agree"] == pytest.approx(0.5) and out["agree_closed"] == pytest.approx(1 / 3)
    bands = {b["band"]: b for b in out["bands"]}
    assert bands[(-0.05, -0.01)]["states"] == 1 and bands[(-0.05, -0.01)]["argmax_open"] == 1.0  # opens, stay preferred
    assert bands[(0.01, 0.05)]["argmax_open"] == 1.0 and bands[(0.05, np.inf)]["argmax_open"] == 0.0
    assert bands[(-0.05, -0.01)]["p_star_open"] == pytest.approx(float(torch.softmax(values[1] / 0.01, -1)[OPEN]))


def test_gripper_lag_trains_a_copy_toward_its_critic_and_leaves_the_run_alone(tmp_path, capsys):
    lag = load_script("benchmarks/gripper_lag.py")
    flags = [
        "--steps",
        "60",
        "--num-demos",
        "1",
        "--eval-every",
        "0",
        "--eval-episodes",
        "1",
        "--training-starts",
        "20",
    ]
    run = tmp_path / "run"
    harc_cli.main(["--out", str(run), *SMALL_RUN_FLAGS, *flags])
    before = (run / "checkpoint.pt").read_bytes()
    core = load_run(run).core.eval()
    states = lag.buffer_states(run)
    obs = {k: torch.as_tensor(np.concatenate([states["policy"][k], states["demo"][k]])) for k in states["policy"]}

    def actor_loss(actor) -> float:  # the gripper's own loss over every stored state
        with torch.no_grad():
            f = core.features(obs)
            logp = torch.log_softmax(actor(f.gripper), -1)
            return float((logp.exp() * (core.alpha_d() * logp - core.method.gripper_values(core, f))).sum(-1).mean())

    rng = np.random.default_rng(0)
    trained = lag.distill(core, copy.deepcopy(core.gripper), lambda f: f.gripper, states, 200, 32, rng)
    assert actor_loss(trained) < actor_loss(core.gripper)
    out = lag.main([str(run), "--steps", "5", "--held-out", "10"])
    assert {"run", "more_steps", "fresh_own_keys", "fresh_all_keys"} <= set(out)
    assert all(0.0 <= out[k]["agree"] <= 1.0 for k in lag.ROWS)
    assert "p*(open) by band" in capsys.readouterr().out
    assert (run / "checkpoint.pt").read_bytes() == before  # the run is only read
    with pytest.raises(SystemExit, match="--held-out"):
        lag.main([str(run), "--held-out", "100000"])
    baseline = tmp_path / "hilserl"
    hilserl_cli.main(["--out", str(baseline), *SMALL_RUN_FLAGS, *flags])
    with pytest.raises(SystemExit, match="acts greedily on its own critic"):
        lag.main([str(baseline), "--steps", "1", "--held-out", "10"])
