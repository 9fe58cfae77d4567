"""The entry-point registry, module:Class specs and checkpoint loading."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from socialrow.agents import Agent, AgentLoadError, load, registered
from socialrow.agents.registry import check


def test_builtins_resolve_through_the_installed_entry_points() -> None:
    entries = registered()
    assert {"idm", "aggressive"} <= set(entries)
    assert entries["idm"].target == "socialrow.agents.rule_based:IDMAgent"
    assert entries["idm"].distribution.startswith("socialrow ")
    assert check("idm") is None
    assert isinstance(load("idm"), Agent)


def test_module_class_spec() -> None:
    agent = load("socialrow.agents.rule_based:AggressiveAgent")
    assert type(agent).__name__ == "AggressiveAgent"


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("no-such-agent", "unknown agent 'no-such-agent'; registered agents: .*idm"),
        ("no_such_module_xyz:Agent", "cannot import module 'no_such_module_xyz'"),
        ("socialrow.agents.rule_based:Nope", "has no attribute 'Nope'"),
        ("socialrow.agents.rule_based:IDMParameters", "lacks reset"),
        ("missing.pt", "does not exist"),
    ],
)
def test_bad_specs_give_one_line_errors(spec: str, message: str) -> None:
    with pytest.raises(AgentLoadError, match=message) as info:
        load(spec)
    assert "\n" not in str(info.value)


class _Linear:
    """A tiny checkpointable agent for the test."""

    def __init__(self, weight: torch.Tensor) -> None:
        self.weight = weight

    @classmethod
    def from_checkpoint(cls, checkpoint: dict) -> _Linear:
        return cls(checkpoint["state_dict"]["weight"])

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, observation: object, info: dict) -> dict:
        return {"maneuver": 1, "control": self.weight.numpy()}


def test_weights_only_checkpoint_roundtrip(tmp_path: Path) -> None:
    path = tmp_path / "agent.pt"
    weight = torch.tensor([0.1, -0.2])
    torch.save({"agent": f"{__name__}:_Linear", "state_dict": {"weight": weight}}, path)
    agent = load(str(path))
    assert torch.equal(agent.weight, weight)  # type: ignore[attr-defined]


def test_checkpoint_with_pickled_code_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "evil.pt"
    torch.save({"agent": "idm", "payload": _Linear(torch.zeros(2))}, path)
    with pytest.raises(AgentLoadError, match="not a weights-only socialrow checkpoint"):
        load(str(path))


def test_corrupt_checkpoint_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "broken.pt"
    path.write_bytes(b"not a checkpoint at all")
    with pytest.raises(AgentLoadError, match=r"broken\.pt"):
        load(str(path))
