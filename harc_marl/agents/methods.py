"""Method registry: `make_method(cfg)` returns the loss set named by `cfg.method` (DESIGN §3, §4)."""

from __future__ import annotations

from harc_marl.config import AgentConfig


def make_method(cfg: AgentConfig):
    from harc_marl.agents.harc import HARC

    if cfg.method == "harc":
        return HARC(decomposed=True)
    if cfg.method == "harc_no_hra":
        return HARC(decomposed=False)
    if cfg.method == "harc_layernorm":
        if cfg.norm != "layer":
            raise ValueError("method 'harc_layernorm' needs norm='layer' (the trainer sets it)")
        return HARC(decomposed=True)
    if cfg.method == "harc_independent":
        from harc_marl.agents.independent import IndependentHARC

        return IndependentHARC()
    if cfg.method == "hilserl":
        from harc_marl.agents.hilserl import HILSERL

        if cfg.norm != "layer":
            raise ValueError("method 'hilserl' uses LayerNorm (DESIGN §4): set norm='layer' (the trainer does)")
        return HILSERL()
    raise ValueError(f"method {cfg.method!r} is not implemented yet")
