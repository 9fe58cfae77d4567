"""Agents: the protocol, the registry (entry-point group ``socialrow.agents``) and built-ins.

>>> from socialrow.agents import load
>>> agent = load("idm")          # a registered name, "module:Class", or a checkpoint path
"""

from socialrow.agents.base import Action, Agent, make_action
from socialrow.agents.registry import (
    ENTRY_POINT_GROUP,
    AgentEntry,
    AgentLoadError,
    load,
    load_checkpoint,
    registered,
)

__all__ = [
    "ENTRY_POINT_GROUP",
    "Action",
    "Agent",
    "AgentEntry",
    "AgentLoadError",
    "load",
    "load_checkpoint",
    "make_action",
    "registered",
]
