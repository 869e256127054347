"""`banana_pnp_v0`, PettingZoo style: `parallel_env()`, `env()` (AEC) and `raw_env` (DESIGN §2.1)."""

from envs.registry import module_functions

parallel_env, env, raw_env = module_functions("banana_pnp_v0")

__all__ = ["parallel_env", "env", "raw_env"]
