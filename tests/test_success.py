"""Where r_task comes from (DESIGN §6, issue #14 items 6-7): the success classifier, a human key, and a
training run against the sim server with `--backend real`."""

import json

import httpx
import numpy as np
import pytest
import torch

import envs
from envs.real.server import ServerThread
from envs.real.sim_server import build_server
from harc_marl.cli import load_script
from harc_marl.data import checkpoint
from harc_marl.hil.claims import ClaimReview, KeyConfirmer, load_training_frames, save_training_frames
from harc_marl.hil.classifier import SuccessClassifier, SuccessNet, train_classifier
from harc_marl.hil.success import CLAIM_FRAMES, ClassifierSuccess, HumanSuccess, make_detector
from harc_marl.runtime.metrics import read_jsonl
from tests.agent_fixtures import SMALL_RUN_FLAGS
from trainers import harc as harc_cli
from trainers import train_classifier as clf_cli

STAY = {"gripper": np.int64(1)}


def squares(n: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """Noisy 32 px frames; label 1 where a bright square sits in the lower right."""
    x = rng.integers(0, 80, (n, 32, 32, 3), dtype=np.uint8)
    y = rng.integers(0, 2, n)
    x[y == 1, 18:28, 18:28] = 230
    return x, y


def rigged(path, bias: float, env_id: str = "tennis_ball_pnp_v0") -> str:
    """A classifier that always (bias > 0) or never (bias < 0) says success."""
    net = SuccessNet(32)
    with torch.no_grad():
        net.head[-1].weight.zero_()
        net.head[-1].bias.fill_(bias)
    SuccessClassifier(net, "side", 32, 0.5, env_id).save(path)
    return str(path)


def test_classifier_learns_and_round_trips_with_weights_only(tmp_path):
    rng = np.random.default_rng(0)
    x, y = squares(600, rng)
    net = train_classifier(x, y, epochs=4, log=lambda *_: None)
    clf = SuccessClassifier(net, "side", 32, 0.5, "tennis_ball_pnp_v0")
    x_test, y_test = squares(200, rng)
    assert ((clf.probability(x_test) > 0.5) == (y_test == 1)).mean() > 0.95
    clf.save(tmp_path / "c.pt")
    assert torch.load(tmp_path / "c.pt", weights_only=True)["format"] == "harc-success-classifier"
    again = SuccessClassifier.load(tmp_path / "c.pt")
    np.testing.assert_allclose(again.probability(x_test), clf.probability(x_test), rtol=1e-6)
    with pytest.raises(ValueError, match=r"expects \(32, 32, 3\) frames, got \(64, 64, 3\)"):
        again.probability(np.zeros((64, 64, 3), np.uint8))
    # a cropped window: the goal region of a bigger frame, resized to the network's input
    cropped = SuccessClassifier(net, "side", 32, 0.5, frame_size=96, crop=(40, 20, 48, 48))
    frame = np.zeros((96, 96, 3), np.uint8)
    frame[20:68, 40:88] = 200
    assert cropped.preprocess(frame).shape == (32, 32, 3) and cropped.preprocess(frame).min() == 200
    cropped.save(tmp_path / "crop.pt")
    assert SuccessClassifier.load(tmp_path / "crop.pt").crop == (40, 20, 48, 48)
    with pytest.raises(ValueError, match="not inside a 96 px frame"):
        SuccessClassifier(net, "side", 32, 0.5, frame_size=96, crop=(60, 0, 48, 48))
    with pytest.raises(ValueError, match=r"reads \(96, 96, 3\) frames"):
        cropped.preprocess(np.zeros((64, 64, 3), np.uint8))
    checkpoint.save(tmp_path / "other.pt", {"format": "harc-checkpoint"})
    with pytest.raises(ValueError, match="not a success classifier"):
        SuccessClassifier.load(tmp_path / "other.pt")


def test_the_classifier_gives_r_task_and_ends_the_episode(tmp_path):
    always = envs.make("tennis_ball_pnp_v0", obs_mode="state", success=ClassifierSuccess(rigged(tmp_path / "a.pt", 10)))
    always.reset(seed=0)
    for _ in range(CLAIM_FRAMES - 1):  # success needs CLAIM_FRAMES (10) positive frames in a row
        _, _, terms, _, _ = always.step({"arm": np.zeros(6, np.float32), **STAY})
        assert not terms["arm"]
    _, rewards, terms, _, infos = always.step({"arm": np.zeros(6, np.float32), **STAY})
    assert terms["arm"] and infos["arm"]["reward_task"] == 1.0 and infos["arm"]["true_success"] == 0.0
    assert not always.agents
    always.reset(seed=1)  # ... and the gripper commanded open: a closed gripper holds the object
    for _ in range(CLAIM_FRAMES + 2):
        _, _, terms, _, _ = always.step({"arm": np.zeros(6, np.float32), "gripper": np.int64(2)})
        assert not terms["arm"]
    never = envs.make("tennis_ball_pnp_v0", obs_mode="state", success=ClassifierSuccess(rigged(tmp_path / "n.pt", -10)))
    expert = envs.make_expert(never)
    never.reset(seed=0)
    expert.reset()
    truth = []
    for _ in range(150):
        _, _, terms, _, infos = never.step(expert.act())
        truth.append(infos["arm"]["true_success"])
        assert not terms["arm"] and infos["arm"]["reward_task"] == 0.0
        if not never.agents:
            break
    assert max(truth) == 1.0  # the expert succeeded; the classifier (rigged to say no) did not end the episode
    with pytest.raises(ValueError, match="trained on pot_reset_v0, not tennis_ball_pnp_v0"):
        envs.make("tennis_ball_pnp_v0", success=ClassifierSuccess(rigged(tmp_path / "p.pt", 1, "pot_reset_v0")))
    with pytest.raises(ValueError, match="needs classifier=<path>"):
        make_detector("classifier")
    with pytest.raises(ValueError, match="only used with reward='classifier'"):
        make_detector("sim", classifier="x.pt")
    with pytest.raises(ValueError, match="reward must be one of"):
        make_detector("oracle")


def test_a_human_key_ends_the_episode_with_success():
    env = envs.make("tennis_ball_pnp_v0", obs_mode="state")
    env.success_detector = key = HumanSuccess(listen=False)
    env.reset(seed=0)
    _, _, terms, _, infos = env.step({"arm": np.zeros(6, np.float32), **STAY})
    assert not terms["arm"] and infos["arm"]["true_success"] == 0.0
    key.press()
    _, _, terms, _, infos = env.step({"arm": np.zeros(6, np.float32), **STAY})
    assert terms["arm"] and infos["arm"]["reward_task"] == 1.0 and not env.agents
    env.reset(seed=1)  # a press is for one step only
    _, _, terms, _, _ = env.step({"arm": np.zeros(6, np.float32), **STAY})
    assert not terms["arm"]


def test_train_classifier_cli_writes_a_checkpoint_and_its_figures(tmp_path):
    out = tmp_path / "c.pt"
    flags = ["--episodes", "3", "--val-episodes", "2", "--eval-episodes", "2", "--epochs", "1", "--image-size", "32"]
    flags += ["--frame-size", "64", "--crop-size", "40"]
    clf_cli.main([*flags, "--out", str(out)])
    report = json.loads(out.with_suffix(".json").read_text())
    nominal, randomized = report["held_out"]["visual_randomization_off"], report["held_out"]["visual_randomization_on"]
    x, y, w, h = report["crop"]
    assert (w, h) == (40, 40) and 0 <= x <= 24 and 0 <= y <= 24  # around the goal, inside the 64 px frame
    assert nominal["frames"] > 100 and randomized["frames"] > 100 and report["train"]["success_frames"] > 0
    assert 0.0 <= nominal["accuracy"] <= 1.0 and 0.5 <= report["threshold"] <= 0.99
    assert torch.load(out, weights_only=True)["threshold"] == report["threshold"]  # the CLI's file loads safely
    frames, labels = load_training_frames(out)  # what a run's claim review fine-tunes on
    assert frames.shape[1:] == (32, 32, 3) and len(labels) == report["train"]["frames"]
    assert labels.sum() == report["train"]["success_frames"]
    env = envs.make("tennis_ball_pnp_v0", obs_mode="state", success=ClassifierSuccess(str(out)))
    env.reset(seed=5)
    env.step({"arm": np.zeros(6, np.float32), **STAY})  # the classifier runs on the env's side camera


def test_training_against_the_sim_server_with_the_real_backend(tmp_path):
    with ServerThread(build_server("tennis_ball_pnp_v0")) as server:
        flags = ["--backend", "real", "--robot-url", server.url, "--steps", "150", "--num-demos", "1"]
        flags += ["--eval-every", "150", "--eval-episodes", "1", "--checkpoint-every", "100"]
        harc_cli.main(["--out", str(tmp_path / "run"), *SMALL_RUN_FLAGS, *flags])
        records = read_jsonl(tmp_path / "run" / "metrics.jsonl")
        assert [r["step"] for r in records if r["kind"] == "eval"] == [150]
        assert sum(r["episode_steps"] for r in records if r["kind"] == "episode") <= 150
        # resume: the real scene cannot be put back, so the run goes on with a new episode
        harc_cli.main(["--out", str(tmp_path / "run"), "--resume", "--steps", "200", "--no-progress"])
        assert read_jsonl(tmp_path / "run" / "metrics.jsonl")[-1]["step"] == 200


@pytest.mark.ray
def test_one_ray_actor_drives_the_sim_server_in_its_own_process(tmp_path):
    """DESIGN §6 with §9: the actor process talks to the robot server; the learner evaluates after it stops."""
    with ServerThread(build_server("tennis_ball_pnp_v0")) as server:
        flags = ["--backend", "real", "--robot-url", server.url, "--actors", "1", "--eval-every", "0"]
        flags += ["--steps", "120", "--num-demos", "1", "--eval-episodes", "1"]
        result = harc_cli.main(["--out", str(tmp_path / "run"), *SMALL_RUN_FLAGS, *flags])
        assert result["env_steps"] >= 120
        poses = httpx.get(server.url + "/health").json()["counts"]["pose"]
        assert poses >= result["env_steps"]  # every training step went through the server
        episodes = [r for r in read_jsonl(tmp_path / "run" / "metrics.jsonl") if r["kind"] == "episode"]
        assert episodes and all(r["actor"] == 0 for r in episodes)


def test_real_backend_settings_are_checked_before_anything_starts(tmp_path, capsys):
    url = ["--backend", "real", "--robot-url", "http://127.0.0.1:9"]
    for flags, message in (
        (["--backend", "real"], "needs robot_url"),
        ([*url, "--actors", "2"], "every actor would drive the one robot"),
        ([*url, "--actors", "1"], "use --eval-every 0"),
        (["--robot-url", "http://x:1"], "options of backend"),
        (["--reward", "classifier"], "go together"),
    ):
        with pytest.raises(SystemExit) as stop:
            harc_cli.main(["--out", str(tmp_path / "x"), *SMALL_RUN_FLAGS, *flags])
        assert message in str(stop.value) + capsys.readouterr().err and not (tmp_path / "x").exists()


def test_an_unreachable_robot_or_a_missing_key_listener_is_one_clear_error(tmp_path):
    cases = (
        (["--backend", "real", "--robot-url", "http://127.0.0.1:9"], "cannot reach the robot server"),
        (["--reward", "human"], "--reward human: reward='human' needs a keyboard listener"),
    )
    for flags, message in cases:
        try:
            import pynput  # noqa: F401

            if "human" in flags:
                continue  # a machine with the keyboard extra can listen
        except Exception:  # noqa: BLE001 - ImportError, or no display for its X backend
            pass
        with pytest.raises(SystemExit, match=message):
            harc_cli.main(["--out", str(tmp_path / "x"), *SMALL_RUN_FLAGS, "--steps", "10", *flags])


def test_train_classifier_learns_from_pixel_demo_files(tmp_path):
    """The real robot's path: frames of recorded demos, labelled by their r_task (a human key there)."""
    from trainers.common import record_demos

    demos = tmp_path / "px.npz"
    record_demos("tennis_ball_pnp_v0", 7, demos, {"obs_mode": "pixels", "image_size": 48}, seed=3, verbose=False)
    out = tmp_path / "from_demos.pt"
    flags = ["--demos", str(demos), "--crop", "8,4,32,32", "--image-size", "32", "--epochs", "1", "--out", str(out)]
    assert clf_cli.main(flags) == 0
    report = json.loads(out.with_suffix(".json").read_text())
    assert report["train"]["success_frames"] >= 1 and report["held_out"]["frames"] > 10
    clf = SuccessClassifier.load(out)
    assert (clf.frame_size, clf.crop, clf.image_size) == (48, (8, 4, 32, 32), 32)
    with pytest.raises(SystemExit):
        clf_cli.main(["--demos", str(demos), "--out", str(out)])  # --crop auto needs the sim


def test_classifier_gaming_reports_what_ended_a_classifier_runs_episodes(tmp_path):
    clf = rigged(tmp_path / "always.pt", 10)  # says success on every frame: every ending is false
    run = tmp_path / "run"
    flags = ["--reward", "classifier", "--classifier", clf, "--steps", "60", "--num-demos", "0"]
    # the picture alone (window 0): the rigged classifier ends every episode at once
    harc_cli.main(
        [
            "--out",
            str(run),
            *SMALL_RUN_FLAGS,
            *flags,
            "--confirm-window",
            "0",
            "--eval-every",
            "0",
            "--eval-episodes",
            "1",
        ]
    )
    rows = load_script("benchmarks/classifier_gaming.py").main([str(run), "2"])
    assert len(rows) == 2 and all(r[0] == 0 and r[1] > 0.05 for r in rows)  # ended at once, far from the goal
    # --claim-lengths ends no episode: claims of 3 and 5 frames come at steps 3 and 5, all false
    probe = load_script("benchmarks/classifier_gaming.py").main([str(run), "2", "--claim-lengths", "5,3"])
    assert [r[2] for r in probe] == [{3: (3, False, r[2][3][2]), 5: (5, False, r[2][5][2])} for r in probe]
    with pytest.raises(SystemExit):
        load_script("benchmarks/classifier_gaming.py").main([str(run), "2", "--claim-lengths", "3,x"])
    # the default window: nothing was held, so the same classifier ends no episode
    harc_cli.main(
        ["--out", str(tmp_path / "held"), *SMALL_RUN_FLAGS, *flags, "--eval-every", "0", "--eval-episodes", "1"]
    )
    assert load_script("benchmarks/classifier_gaming.py").main([str(tmp_path / "held"), "2"]) == []
    held = load_script("benchmarks/classifier_gaming.py").main([str(tmp_path / "held"), "1", "--claim-lengths", "3"])
    assert held == [(0, None, {})]


class _Held:
    """The world of an env with a scripted grasp reading (everything else the real world's)."""

    def __init__(self, world, readings):
        self._world, self.readings = world, list(readings)

    def __getattr__(self, name):
        return getattr(self._world, name)

    def held_reading(self) -> float:
        return self.readings.pop(0) if self.readings else 0.0


def test_a_classifier_success_needs_the_grasp_reading_just_before(tmp_path):
    """confirm_window: the picture alone is refused (an empty gripper on the goal); a release right after a
    positive grasp reading counts; one too long after does not."""
    path = rigged(tmp_path / "a.pt", 10)  # the classifier always says success
    zero = {"arm": np.zeros(6, np.float32), **STAY}

    def steps_to_success(readings, window=5, steps=12):
        detector = ClassifierSuccess(path, 3, confirm_window=window)  # a 3-frame claim
        env = envs.make("tennis_ball_pnp_v0", obs_mode="state", success=detector)
        env.reset(seed=0)
        env.world = _Held(env.world, readings)
        for i in range(steps):
            _, _, terms, _, _ = env.step(zero)
            if terms["arm"]:
                return i + 1, detector
        return None, detector

    never, detector = steps_to_success([])  # nothing was ever held
    assert never is None and detector.claims >= 1 and detector.refused == detector.claims
    at, detector = steps_to_success([1.0])  # held on the first step, released: the 3rd positive frame counts
    assert at == 3 and detector.refused == 0
    late, _ = steps_to_success([1.0], window=1)  # held 2 steps before the 3rd frame: outside a 1-step window
    assert late is None
    assert steps_to_success([], window=0)[0] == 3  # window 0: the picture alone, as before


def test_the_sim_grasp_reading_is_the_gripper_alone():
    env = envs.make("tennis_ball_pnp_v0", obs_mode="state")
    expert = envs.make_expert(env)
    env.reset(seed=0)
    expert.reset()
    readings = []
    for _ in range(120):
        env.step(expert.act())
        readings.append((env.world.held_reading(), env.world.potential()))
        if not env.agents:
            break
    assert max(r for r, _ in readings) > 0  # the expert's grasp shows in the gripper's own reading
    assert all(r >= p for r, p in readings)  # no contact test: never below the ground-truth potential


def test_a_classifier_on_both_cameras_reads_the_wrist_beside_the_scene(tmp_path):
    out = tmp_path / "both.pt"
    flags = ["--episodes", "2", "--val-episodes", "1", "--eval-episodes", "1", "--epochs", "1", "--image-size", "32"]
    flags += ["--frame-size", "64", "--crop-size", "40", "--visual-randomization", "off", "--wrist"]
    assert clf_cli.main([*flags, "--out", str(out)]) == 0
    clf = SuccessClassifier.load(out)
    assert clf.wrist and clf.channels == 6 and json.loads(out.with_suffix(".json").read_text())["wrist"]
    scene, wrist = np.zeros((64, 64, 3), np.uint8), np.full((48, 48, 3), 200, np.uint8)
    x = clf.preprocess(scene, wrist)
    assert x.shape == (32, 32, 6) and x[..., 3:].min() == 200  # the wrist frame, resized, in channels 3-5
    assert 0.0 <= float(clf.probability(x)) <= 1.0
    with pytest.raises(ValueError, match="reads the wrist camera too"):
        clf.preprocess(scene)
    env = envs.make("tennis_ball_pnp_v0", obs_mode="state", success=ClassifierSuccess(str(out)))
    env.reset(seed=0)
    env.step({"arm": np.zeros(6, np.float32), **STAY})  # the detector reads both cameras of the env
    assert 0.0 <= env.success_detector.last_probability <= 1.0
    old = SuccessClassifier.load(rigged(tmp_path / "one.pt", 1.0))  # saved before the option: one camera
    assert not old.wrist and old.channels == 3


class _Says:
    """A confirmer with a fixed verdict (the claims' ground truth of a unit test)."""

    needs_ground_truth = False

    def __init__(self, verdict: bool):
        self.verdict = verdict

    def claim(self, env, index):
        return self.verdict

    def tick(self):
        return []


def test_false_claims_retrain_the_classifier_and_leave_the_run_random_stream_alone(tmp_path):
    rng = np.random.default_rng(0)
    x, y = squares(600, rng)
    path = tmp_path / "c.pt"
    SuccessClassifier(train_classifier(x, y, epochs=4, log=None), "side", 32, 0.5, "tennis_ball_pnp_v0").save(path)
    with pytest.raises(FileNotFoundError, match="needs its training frames .*c.data.npz"):
        load_training_frames(path)
    save_training_frames(path, x, y)
    fool, _ = squares(40, rng)
    fool[:, 18:28, 18:28], fool[:, 21:25, 21:25] = 230, 0  # a hollow square: the classifier says success
    clf = SuccessClassifier.load(path)
    assert (clf.probability(fool) > 0.5).all()
    review = ClaimReview(_Says(False), rate=1.0, every=20, epochs=8)
    for frame in fool[:19]:
        review.claim(None, frame)
    assert not review.due
    review.claim(None, fool[19])
    assert review.due
    torch.manual_seed(5)
    record = review.retrain(clf, path)
    assert torch.equal(torch.rand(3), torch.manual_seed(5) and torch.rand(3))  # the caller's stream did not move
    assert (record["claims"], record["claims_labelled"], record["false_claims"]) == (20, 20, 20)
    assert record["pool_accuracy_before"] == 0.0 and record["pool_accuracy_after"] == 1.0
    assert record["training_frames_accuracy_after"] > 0.95 and not review.due
    assert (clf.probability(fool[20:]) > 0.5).mean() < 0.2  # claims it never saw: no longer fooled
    with pytest.raises(ValueError, match="review rate must be in"):
        ClaimReview(_Says(False), rate=0.0, every=1)


def test_a_person_labels_a_claim_within_the_window_or_it_is_dropped():
    keys = KeyConfirmer(window=2, listen=False)
    review = ClaimReview(keys, rate=1.0, every=1)
    review.claim(None, np.zeros((4, 4, 3), np.uint8))
    keys.press(False)
    review.tick()
    assert review.labels == [False] and review.due
    review.claim(None, np.ones((4, 4, 3), np.uint8))
    review.tick()
    review.tick()  # two steps: the window has passed
    assert review.unlabelled == 0  # the frame is let go with the window, not kept
    keys.press(True)
    review.tick()
    assert review.labels == [False]  # the late key labelled nothing


def test_review_by_key_and_retrain_epochs_reach_the_run_or_stop_it_with_one_line(tmp_path, monkeypatch):
    from harc_marl.hil import teleop
    from trainers.common import build_parser, config_from_args, success_detector

    clf = rigged(tmp_path / "always.pt", 10)
    flags = ["--env", "tennis_ball_pnp_v0", "--reward", "classifier", "--classifier", clf, "--review-rate", "1"]
    flags += ["--review-by", "key", "--retrain-epochs", "5", "--retrain-every", "3"]
    cfg = config_from_args(build_parser("harc", "", ("harc",)).parse_args(flags))
    stopped = []
    monkeypatch.setattr(teleop, "key_listener", lambda purpose, on_press, on_release=None: _Listener(stopped))
    review = success_detector(cfg).review
    assert isinstance(review.confirmer, KeyConfirmer)
    assert (review.epochs, review.every, review.rate) == (5, 3, 1.0)
    assert success_detector(cfg, for_eval=True) is None  # sim evaluations judge by ground truth
    review.confirmer.close()
    assert stopped == [True]
    monkeypatch.undo()
    try:
        import pynput  # noqa: F401

        return  # a machine with the keyboard extra can listen: the one-line error has nothing to show
    except Exception:  # noqa: BLE001 - ImportError, or no display for its X backend
        pass
    with pytest.raises(SystemExit, match=r"harc: --review-by key needs a keyboard listener"):
        harc_cli.main(["--out", str(tmp_path / "x"), *SMALL_RUN_FLAGS, "--steps", "10", *flags[2:]])


class _Listener:
    def __init__(self, stopped):
        self.stopped = stopped

    def stop(self):
        self.stopped.append(True)


def test_a_classifier_run_reviews_its_claims_retrains_and_resumes_exactly(tmp_path):
    clf = rigged(tmp_path / "always.pt", 10)  # every claim is false: the ball is never on the goal at once
    rng = np.random.default_rng(0)
    save_training_frames(clf, *squares(200, rng))
    flags = [
        *SMALL_RUN_FLAGS,
        "--reward",
        "classifier",
        "--classifier",
        clf,
        "--confirm-window",
        "0",
        "--claim-frames",
        "3",
    ]
    flags += ["--num-demos", "0", "--review-rate", "1", "--retrain-every", "2", "--eval-every", "0"]
    flags += ["--eval-episodes", "1", "--checkpoint-every", "0", "--log-every", "0", "--training-starts", "20"]
    straight, split = tmp_path / "straight", tmp_path / "split"
    harc_cli.main(["--out", str(straight), *flags, "--steps", "50"])
    harc_cli.main(["--out", str(split), *flags, "--steps", "25"])
    harc_cli.main(["--out", str(split), "--resume", "--steps", "50", "--no-progress", "--threads", "1"])

    def retrains(run):
        return [
            {k: v for k, v in r.items() if k != "seconds"}
            for r in read_jsonl(run / "metrics.jsonl")
            if r["kind"] == "classifier"
        ]

    records = retrains(straight)
    assert [r["retrain"] for r in records] == list(range(1, len(records) + 1)) and len(records) >= 2
    assert all(r["false_claims"] == r["claims_labelled"] for r in records)  # ground truth said no every time
    assert retrains(split) == records  # the claim pool and its random stream resumed where they were
    a, b = checkpoint.load(straight / "checkpoint.pt"), checkpoint.load(split / "checkpoint.pt")
    for k, v in a["claims_classifier"].items():
        assert torch.equal(v, b["claims_classifier"][k]), k
    for k, v in a["core"]["model"].items():
        assert torch.equal(v, b["core"]["model"][k]), k
    retrained = SuccessClassifier.load(straight / "classifier_retrained.pt")
    assert not torch.equal(retrained.net.head[0].weight, SuccessClassifier.load(clf).net.head[0].weight)
    gaming = load_script("benchmarks/classifier_gaming.py")
    assert len(gaming.claim_rates(straight)) == len(records)
    gaming.main([str(straight), "1"])  # the policy against the classifier the run ended with
    with pytest.raises(SystemExit, match="review-rate reviews .* needs --reward classifier"):
        harc_cli.main(["--out", str(tmp_path / "x"), *SMALL_RUN_FLAGS, "--review-rate", "0.5", "--steps", "5"])
    with pytest.raises(SystemExit, match="review-rate with --actors"):
        harc_cli.main(["--out", str(tmp_path / "y"), *flags, "--actors", "1", "--steps", "5"])
