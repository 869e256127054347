"""Latency of the real backend on loopback (docs/design.md §6), against `python -m envs.real.sim_server`.

    python benchmarks/real_latency.py --out docs/results/real

Prints and writes (latency.json, latency.md):
- command round trips (GET /state, POST /gripper, POST /pose) p50 / p99, the sim server stepping at once;
- the env's step time over loopback (state observations), p50 / p99;
- with the server in real time (`--realtime`, 10 Hz like an arm) and pixel observations from 2 cameras
  (the server's MJPEG streams read by OpenCV): the step period p50 / p99, the share of periods within
  +-10 % of 100 ms, and the age of the camera frames when the env reads them;
- the watchdog's reaction: time from the last /pose to the hold, over repeated silences (timeout 300 ms).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

import envs  # noqa: E402
from envs.real.client import RobotClient  # noqa: E402
from harc_marl.cli import HelpFormatter  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class SimServer:
    """`python -m envs.real.sim_server` in its own process (its own GIL, as a robot's server would be)."""

    def __init__(self, env_id: str, realtime: bool):
        self.port = free_port()
        cmd = [sys.executable, "-m", "envs.real.sim_server", "--env", env_id, "--port", str(self.port)]
        self.proc = subprocess.Popen([*cmd, *(["--realtime"] if realtime else [])], cwd=ROOT)
        self.url = f"http://127.0.0.1:{self.port}"
        deadline = time.monotonic() + 60
        while True:
            try:
                RobotClient(self.url, timeout=1).health()
                return
            except Exception:  # noqa: BLE001 - not up yet
                if time.monotonic() > deadline or self.proc.poll() is not None:
                    raise RuntimeError("the sim server did not start") from None
                time.sleep(0.2)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.proc.terminate()
        self.proc.wait(timeout=10)


def pct(xs, unit=1000.0) -> dict:
    a = np.asarray(xs) * unit
    return {"p50": round(float(np.percentile(a, 50)), 2), "p99": round(float(np.percentile(a, 99)), 2), "n": len(a)}


def round_trips(url: str, n: int) -> dict:
    c = RobotClient(url)
    state = c.request("GET", "/state")
    pose = {"pos": state["tcp_pos"], "mat": state["tcp_mat"]}
    out = {}
    for name, method, path, body in (
        ("GET /state", "GET", "/state", None),
        ("POST /gripper", "POST", "/gripper", {"closed": False}),
        ("POST /pose (one sim step)", "POST", "/pose", pose),
    ):
        c.round_trips.clear()
        for _ in range(n):
            c.request(method, path, body)
        out[name] = pct(c.round_trips)
    c.close()
    return out


def env_steps(url: str, n: int, obs_mode: str, cameras=None, image_size: int = 64) -> dict:
    env = envs.make(
        "tennis_ball_pnp_v0", backend="real", robot_url=url, obs_mode=obs_mode, cameras=cameras, image_size=image_size
    )
    expert = envs.make_expert(env)
    times, ages, periods = [], [], []
    env.reset(seed=0)
    expert.reset()
    last = time.perf_counter()
    ep = 0
    for _ in range(n):
        if not env.agents:
            ep += 1
            env.reset(seed=ep)
            expert.reset()
            last = time.perf_counter()
        action = expert.act()
        t0 = time.perf_counter()
        env.step(action)
        t1 = time.perf_counter()
        times.append(t1 - t0)
        periods.append(t1 - last)
        last = t1
        if cameras:
            now = time.monotonic()
            ages += [now - cam.read()[1] for cam in env._cameras.values()]
    n_cameras = len(env._cameras)
    env.close()
    out = {"step": pct(times), "period": pct(periods[1:])}
    if cameras:
        p = np.asarray(periods[1:])
        out["periods_within_10pct_of_100ms"] = round(float(np.mean(np.abs(p - 0.1) <= 0.01)), 3)
        out["frame_age_at_read"] = pct(ages)
        out["cameras"] = n_cameras
    return out


def watchdog(url: str, repeats: int) -> dict:
    c = RobotClient(url)
    state = c.request("GET", "/state")
    pose = {"pos": state["tcp_pos"], "mat": state["tcp_mat"]}
    held = 0
    for _ in range(repeats):
        c.request("POST", "/pose", pose)
        time.sleep(0.5)
        held += bool(c.request("GET", "/state")["held"])
    reaction = c.health()["watchdog_reaction_s"][-repeats:]
    c.close()
    return {"held_after_silence": f"{held}/{repeats}", "reaction": pct(reaction), "timeout_ms": 300}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    p.add_argument("--n", type=int, default=300, help="requests / steps per measurement")
    p.add_argument("--out", default="", help="folder for latency.json and latency.md")
    args = p.parse_args(argv)
    res: dict = {}
    with SimServer("tennis_ball_pnp_v0", realtime=False) as srv:
        res["round_trip_ms"] = round_trips(srv.url, args.n)
        res["env_step_state_ms"] = env_steps(srv.url, args.n, "state")
        res["watchdog_ms"] = watchdog(srv.url, 10)
    with SimServer("tennis_ball_pnp_v0", realtime=True) as srv:
        res["realtime_10hz_pixels_2_cameras_ms"] = env_steps(srv.url, min(args.n, 200), "pixels", cameras="server")
    res["command"] = "python benchmarks/real_latency.py " + " ".join(argv if argv is not None else sys.argv[1:])
    print(json.dumps(res, indent=2))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "latency.json").write_text(json.dumps(res, indent=2))
        rt = res["realtime_10hz_pixels_2_cameras_ms"]
        lines = [
            "# Real backend latency on loopback (sim server, 2-core CPU machine)",
            "",
            f"`{res['command']}`",
            "",
            "| measurement | p50 (ms) | p99 (ms) | n |",
            "|---|---|---|---|",
            *(f"| round trip {k} | {v['p50']} | {v['p99']} | {v['n']} |" for k, v in res["round_trip_ms"].items()),
            f"| env step, state obs | {res['env_step_state_ms']['step']['p50']} | "
            f"{res['env_step_state_ms']['step']['p99']} | {res['env_step_state_ms']['step']['n']} |",
            f"| 10 Hz real-time server, pixels, 2 cameras: step period | {rt['period']['p50']} | {rt['period']['p99']} "
            f"| {rt['period']['n']} |",
            f"| same: camera frame age at read | {rt['frame_age_at_read']['p50']} | {rt['frame_age_at_read']['p99']} "
            f"| {rt['frame_age_at_read']['n']} |",
            f"| watchdog reaction (timeout 300 ms) | {res['watchdog_ms']['reaction']['p50']} | "
            f"{res['watchdog_ms']['reaction']['p99']} | {res['watchdog_ms']['reaction']['n']} |",
            "",
            f"Periods within +-10 % of 100 ms: {rt['periods_within_10pct_of_100ms']:.1%}; "
            f"held after each 0.5 s silence: {res['watchdog_ms']['held_after_silence']}.",
        ]
        (out / "latency.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
