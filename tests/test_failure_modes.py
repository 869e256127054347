"""benchmarks/failure_modes.py: what the world saw in a policy's failed episodes (docs/design.md §5)."""

import numpy as np

import envs
from harc_marl.runtime.rollout import run_episode
from tests.agent_fixtures import SMALL_RUN_FLAGS, load_script
from trainers import harc as harc_cli

modes = load_script("benchmarks/failure_modes.py")


def trace_of(held, closed, dist, placed) -> object:
    trace = modes.EpisodeTrace(task=None)
    trace.held, trace.closed, trace.dist, trace.placed = list(held), list(closed), list(dist), list(placed)
    return trace


def test_each_failure_is_named_by_what_the_world_saw():
    f, t = False, True
    cases = [
        (trace_of([f, f, f], [f, f, f], [0.3] * 3, [f] * 3), "never_closed", {}),
        (trace_of([f, f, f], [f, t, t], [0.3] * 3, [f] * 3), "closed_without_grasp", {}),
        (trace_of([f, t, t], [f, t, t], [0.3, 0.2, 0.1], [f] * 3), "held_to_the_end", {"distance": 0.1}),
        (trace_of([f, t, f], [t, t, f], [0.3, 0.2, 0.2], [f] * 3), "opened_off_the_goal", {"distance": 0.2}),
        (trace_of([f, t, f], [t, t, t], [0.3, 0.25, 0.3], [f] * 3), "slipped", {"distance": 0.25}),
        (trace_of([f, t, f], [t, t, f], [0.3, 0.01, 0.01], [f, t, t]), "let_go_on_the_goal", {"distance": 0.01}),
    ]
    for trace, outcome, figures in cases:
        got, values = trace.classify(success=False)
        assert got == outcome
        assert {k: values[k] for k in figures} == figures
        if outcome not in ("never_closed", "closed_without_grasp"):
            assert values["first_grasp"] == 1
    assert trace_of([f, t, f], [t, t, f], [0.3, 0.0, 0.0], [f, t, t]).classify(success=True)[0] == "success"


def test_the_trace_reads_the_sims_ground_truth():
    env = envs.make("tennis_ball_pnp_v0")
    still = {"arm": np.zeros(6, np.float32)}
    for gripper, outcome in ((0, "never_closed"), (2, "closed_without_grasp")):  # open / close, arm still
        trace = modes.EpisodeTrace(env.task)
        info, _ = run_episode(
            env,
            lambda o, i, g=gripper: {**still, "gripper": np.int64(g)},
            seed=3,
            on_reset=trace,
            on_step=trace,
        )
        assert trace.classify(info["is_success"] > 0.5)[0] == outcome
    expert = envs.make_expert(env)
    trace = modes.EpisodeTrace(env.task)
    info, _ = run_episode(
        env,
        lambda o, i: expert.act(),
        seed=3,
        on_reset=lambda *_: (expert.reset(), trace.record()),
        on_step=lambda *_: trace.record(),
    )
    outcome, figures = trace.classify(info["is_success"] > 0.5)
    assert outcome == "success" and figures["first_grasp"] > 0 and any(trace.held) and not trace.held[-1]
    env.close()


def test_failure_modes_reads_a_run_and_counts_every_episode(tmp_path, capsys):
    run = tmp_path / "run"
    harc_cli.main(
        [
            "--out",
            str(run),
            *SMALL_RUN_FLAGS,
            "--steps",
            "40",
            "--num-demos",
            "1",
            "--eval-every",
            "0",
            "--eval-episodes",
            "1",
            "--training-starts",
            "20",
        ]
    )
    result = modes.main([str(run), "--episodes", "2"])
    assert sum(result["counts"].values()) == 2
    assert set(result["counts"]) <= {"success", *modes.FAILURES}
    assert "outcome" in capsys.readouterr().out
