"""The env id registry: `make(env_id, backend, **kwargs)` and PettingZoo registration (DESIGN §2.1, §8)."""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable

from pettingzoo.utils import parallel_to_aec, wrappers

from envs.options import check_options
from envs.pettingzoo_env import HarcParallelEnv
from envs.tasks.base import Task

# id -> "module:TaskClass"; one module per task under envs/tasks/.
_TASKS: dict[str, str] = {
    "tennis_ball_pnp_v0": "envs.tasks.tennis_ball_pnp:TennisBallPnP",
    "banana_pnp_v0": "envs.tasks.banana_pnp:BananaPnP",
    "pot_reset_v0": "envs.tasks.pot_reset:PotReset",
    "block_relocation_v0": "envs.tasks.block_relocation:BlockRelocation",
}
ENV_IDS: tuple[str, ...] = tuple(_TASKS)


def task_class(env_id: str) -> type[Task]:
    if not isinstance(env_id, str) or env_id not in _TASKS:
        raise ValueError(f"unknown env id {env_id!r}; known ids: {', '.join(ENV_IDS)}")
    module, cls = _TASKS[env_id].split(":")
    return getattr(importlib.import_module(module), cls)


def parse_cameras(cameras):
    """`cameras` as given on a command line: "" (none), "server", or JSON {key: device index, file or URL}."""
    if not isinstance(cameras, str):
        return cameras
    if cameras in ("", "server"):
        return cameras or None
    try:
        parsed = json.loads(cameras)
    except json.JSONDecodeError as err:
        raise ValueError(f"cameras must be 'server' or JSON {{key: source}}, got {cameras!r} ({err})") from None
    if not isinstance(parsed, dict):
        raise ValueError(f"cameras JSON must be an object {{key: source}}, got {cameras!r}")
    return {k: int(v) if isinstance(v, str) and v.isdigit() else v for k, v in parsed.items()}


def make(
    env_id: str,
    backend: str = "sim",
    robot_url: str | None = None,
    cameras: dict | str | None = None,
    robot_token: str | None = None,
    **kwargs,
) -> HarcParallelEnv:
    """Build the parallel env of a registered task; `kwargs` go to `HarcParallelEnv`.

    `backend="real"` builds it over the robot server at `robot_url` (protocol v1, DESIGN §6) with
    `cameras` {observation key: OpenCV source} or "server" (the server's streams); `robot_token` defaults
    to $HARC_ROBOT_TOKEN."""
    task_cls = task_class(env_id)
    cameras = parse_cameras(cameras)
    vr = kwargs.get("visual_randomization", False)
    check_options(
        backend=backend, robot_url=robot_url, cameras=cameras, visual_randomization=vr
    )  # the env checks the rest
    if backend == "sim":
        return HarcParallelEnv(task_cls(), **kwargs)
    from envs.real.world import RealWorld

    task = task_cls()
    return HarcParallelEnv(task, RealWorld(task, robot_url, cameras=cameras, token=robot_token), **kwargs)


def make_aec(env_id: str, **kwargs):
    """The AEC form of an env, wrapped like PettingZoo's own envs."""
    env = parallel_to_aec(make(env_id, **kwargs))
    return wrappers.OrderEnforcingWrapper(env)


def make_gymnasium(env_id: str, backend: str = "sim", **kwargs):
    """The env as one Gymnasium env (Dict observation of both agents, Dict action), for single-agent tools."""
    from envs.gymnasium_env import JointGymnasiumEnv

    return JointGymnasiumEnv(make(env_id, backend=backend, **kwargs))


def make_expert(env):
    """The scripted expert of an env made by `make` (DESIGN §2.4); call `reset()` after each `env.reset`.
    Over a sim server it is the server's expert (it needs ground truth); a real robot has none."""
    base = getattr(env, "unwrapped", env)
    if not isinstance(base, HarcParallelEnv):  # the Gymnasium view wraps the parallel env
        base = getattr(base, "env", base)
    if not isinstance(base, HarcParallelEnv):
        raise ValueError(f"make_expert needs an env made by envs.make, got {type(env).__name__}")
    world = base.world
    if type(world).__name__ == "RealWorld":
        if not world.has_ground_truth:
            raise ValueError(
                "the scripted expert needs the sim's ground truth, which a real robot server does not report: "
                "use a teleop operator (--operator keyboard|gamepad|spacemouse) and recorded demos"
            )
        from envs.real.client import RemoteExpert

        return RemoteExpert(world.client)
    return base.task.make_expert(base)


def module_functions(env_id: str) -> tuple[Callable, Callable, type]:
    """`parallel_env`, `env` and `raw_env` for a PettingZoo-style `<task>_v0` module."""

    def parallel_env(**kwargs) -> HarcParallelEnv:
        return make(env_id, **kwargs)

    def env(**kwargs):
        return make_aec(env_id, **kwargs)

    class raw_env(HarcParallelEnv):  # noqa: N801 (PettingZoo's name)
        def __init__(self, **kwargs):
            super().__init__(task_class(env_id)(), **kwargs)

    parallel_env.__doc__ = f"`{env_id}` as a PettingZoo ParallelEnv."
    env.__doc__ = f"`{env_id}` as a PettingZoo AECEnv."
    raw_env.__name__ = raw_env.__qualname__ = "raw_env"
    return parallel_env, env, raw_env


def _register_with_pettingzoo() -> None:
    """Make `pettingzoo.make("parallel", "harc/<id>")` work where PettingZoo has a registry (>= 1.27)."""
    try:
        import pettingzoo
    except ImportError:  # pragma: no cover
        return
    register = getattr(pettingzoo, "register", None)
    if register is None:  # pragma: no cover - older PettingZoo
        return
    for env_id in ENV_IDS:
        module = f"envs.{env_id}"
        register("parallel", f"harc/{env_id}", entry_point=f"{module}:parallel_env")
        register("aec", f"harc/{env_id}", entry_point=f"{module}:env")


def _register_with_gymnasium() -> None:
    """Make `gymnasium.make("harc/<id>", **kw)` build the joint Gymnasium view."""
    import gymnasium

    for env_id in ENV_IDS:
        name = f"harc/{env_id}"
        if name not in gymnasium.registry:
            gymnasium.register(id=name, entry_point="envs.registry:make_gymnasium", kwargs={"env_id": env_id})


_register_with_pettingzoo()
_register_with_gymnasium()
