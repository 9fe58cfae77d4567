"""Shared fixtures of the SF-HLDM tests: one ``--quick`` training run per session."""

from __future__ import annotations

import time
from collections.abc import Iterator
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest
import torch

from socialrow.agents import registry

SFHLDM_ENTRY_POINTS = {
    "sf-hldm": "socialrow.agents.sfhldm.agent:SFHLDMAgent",
    "sf-hldm-s": "socialrow.agents.sfhldm.agent:SFHLDMSAgent",
    "sf-hldm-e": "socialrow.agents.sfhldm.agent:SFHLDMEAgent",
}


@pytest.fixture(autouse=True)
def _one_thread() -> Iterator[None]:
    """Tiny networks on shared CPUs: one torch thread is fastest and keeps timings stable."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture
def sfhldm_entry_points(monkeypatch: pytest.MonkeyPatch) -> None:
    """The ``socialrow.agents`` entry points of SF-HLDM, whether or not the install has them."""
    found = registry._entry_points()
    for name, value in SFHLDM_ENTRY_POINTS.items():
        found.setdefault(name, EntryPoint(name=name, value=value, group=registry.ENTRY_POINT_GROUP))
    monkeypatch.setattr(registry, "_entry_points", lambda: dict(found))


@pytest.fixture(scope="session")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, float, str]:
    """``sf-hldm --quick`` through the typer app in-process: (out dir, seconds, output)."""
    import typer
    from typer.testing import CliRunner

    from socialrow.agents.sfhldm.cli import register

    app = typer.Typer()
    register(app)
    out = tmp_path_factory.mktemp("quick") / "run"
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    start = time.perf_counter()
    result = CliRunner().invoke(app, ["sf-hldm", "--quick", "--seed", "3", "--out", str(out)])
    elapsed = time.perf_counter() - start
    torch.set_num_threads(threads)
    assert result.exit_code == 0, result.output
    return out, elapsed, result.output
