"""Finding and loading agents: entry points, ``module:Class`` strings and checkpoints.

Every agent — the built-ins too — is registered in the entry-point group ``socialrow.agents``
of some installed distribution's metadata, and imported only when asked for. A plugin whose
import fails is reported with its name and error; the other agents still load.
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path
from typing import Any

from socialrow.agents.base import Agent

ENTRY_POINT_GROUP = "socialrow.agents"


class AgentLoadError(ValueError):
    """An agent spec that cannot be resolved, imported or built (one-line message)."""


@dataclass(frozen=True)
class AgentEntry:
    """One registered agent."""

    name: str
    """Name used in ``--agent NAME``."""
    target: str
    """``module:attribute`` the entry point names."""
    distribution: str
    """Installed distribution (and version) that registers it."""


def _entry_points() -> dict[str, EntryPoint]:
    found: dict[str, EntryPoint] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name, ep)
    return found


def registered() -> dict[str, AgentEntry]:
    """Every agent name registered in the ``socialrow.agents`` group, sorted by name."""
    out = {}
    for name, ep in sorted(_entry_points().items()):
        dist = ep.dist
        source = f"{dist.name} {dist.version}" if dist is not None else "?"
        out[name] = AgentEntry(name=name, target=ep.value, distribution=source)
    return out


def check(name: str) -> str | None:
    """Import a registered agent; the error text if its import fails, else None."""
    try:
        _load_entry_point(name)
    except AgentLoadError as exc:
        return str(exc)
    return None


def _load_entry_point(name: str) -> Any:
    eps = _entry_points()
    if name not in eps:
        known = ", ".join(sorted(eps)) or "none"
        raise AgentLoadError(f"unknown agent {name!r}; registered agents: {known}")
    try:
        return eps[name].load()
    except Exception as exc:  # a broken plugin must not take the others down
        raise AgentLoadError(
            f"agent {name!r} ({eps[name].value}) failed to import: {type(exc).__name__}: {exc}"
        ) from exc


def _import_target(spec: str) -> Any:
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise AgentLoadError(f"agent spec {spec!r} must look like 'package.module:ClassName'")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:
        raise AgentLoadError(
            f"cannot import module {module_name!r} for agent {spec!r}: {type(exc).__name__}: {exc}"
        ) from exc
    obj: Any = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise AgentLoadError(f"module {module_name!r} has no attribute {attr!r}") from None
    return obj


def _instantiate(factory: Any, spec: str, kwargs: dict[str, Any]) -> Agent:
    try:
        agent = factory(**kwargs) if callable(factory) else factory
    except Exception as exc:
        raise AgentLoadError(f"cannot build agent {spec!r}: {type(exc).__name__}: {exc}") from exc
    if not isinstance(agent, Agent):
        raise AgentLoadError(
            f"agent {spec!r} gives a {type(agent).__name__}, which lacks reset(seed) and "
            "act(observation, info)"
        )
    return agent


def load_checkpoint(path: Path) -> Agent:
    """Build an agent from a weights-only checkpoint.

    The file is a ``torch.save``'d dict holding ``"agent"`` (a registered name or
    ``module:Class``) and whatever that class's ``from_checkpoint(checkpoint: dict)`` needs
    (typically ``"state_dict"`` and ``"config"``). It is read with ``weights_only=True``: a
    checkpoint that pickles code is refused.
    """
    import torch

    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise AgentLoadError(f"{path}: not a weights-only socialrow checkpoint ({reason})") from exc
    if not isinstance(checkpoint, dict) or not isinstance(checkpoint.get("agent"), str):
        raise AgentLoadError(f"{path}: checkpoint has no 'agent' entry naming its agent type")
    name = checkpoint["agent"]
    factory = _import_target(name) if ":" in name else _load_entry_point(name)
    builder = getattr(factory, "from_checkpoint", None)
    if builder is None:
        raise AgentLoadError(f"{path}: agent {name!r} cannot be built from a checkpoint")
    try:
        agent = builder(checkpoint)
    except Exception as exc:
        raise AgentLoadError(f"{path}: cannot restore agent {name!r}: {exc}") from exc
    return _instantiate(agent, str(path), {})


def load_sb3(path: str) -> Agent:
    """Build a :class:`~socialrow.agents.sb3.SB3Agent` from a stable-baselines3 model zip.

    Raises:
        AgentLoadError: with a one-line reason (missing file, not an SB3 model, wrong action).
    """
    try:
        from socialrow.agents.sb3 import SB3Agent, SB3ModelError
    except ImportError as exc:
        raise AgentLoadError(f"agent 'sb3:{path}' needs stable-baselines3: {exc}") from exc
    try:
        return SB3Agent(path)
    except SB3ModelError as exc:
        raise AgentLoadError(str(exc)) from exc
    except Exception as exc:
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        message = f"cannot build agent 'sb3:{path}': {type(exc).__name__}: {reason}"
        raise AgentLoadError(message) from exc


def load(spec: str, **kwargs: Any) -> Agent:
    """Build an agent from a registered name, ``module:Class`` or a checkpoint path.

    Args:
        spec: ``idm``, ``aggressive``, any name in the ``socialrow.agents`` entry-point group,
            ``package.module:ClassName``, a path to a ``.pt`` checkpoint, or
            ``sb3:path/to/model.zip`` (a stable-baselines3 model of the flat action).
        **kwargs: keyword arguments for the agent's constructor.

    Raises:
        AgentLoadError: with a one-line reason.
    """
    spec = spec.strip()
    if spec.startswith("sb3:"):
        return load_sb3(spec.removeprefix("sb3:"))
    path = Path(spec)
    if path.suffix in {".pt", ".pth", ".ckpt"} or (path.exists() and path.is_file()):
        if not path.is_file():
            raise AgentLoadError(f"checkpoint {spec!r} does not exist")
        return load_checkpoint(path)
    factory = _import_target(spec) if ":" in spec else _load_entry_point(spec)
    if inspect.isclass(factory) or callable(factory):
        return _instantiate(factory, spec, kwargs)
    raise AgentLoadError(f"agent {spec!r} names a {type(factory).__name__}, not a class")
