"""One shared agent core; the methods differ only in their losses (DESIGN §3, §4)."""

from harc_marl.agents.core import AgentCore, AgentSpec, NonFiniteLossError
from harc_marl.agents.policy import Policy

__all__ = ["AgentCore", "AgentSpec", "NonFiniteLossError", "Policy"]
