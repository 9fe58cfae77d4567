"""What every ``socialrow`` command-line app shares: the one-line error, option checks, the runner.

Bad input ends with ``error: --option VALUE: reason`` on one stderr line and exit code 2, never a
traceback; the reason is printed as typed (rich markup escaped, so ``[s]`` or a path with
brackets stays). Commands check every option with the ``check_*`` helpers before any work
starts and before anything under ``--out`` is created or replaced; each helper returns the value
it accepted or raises the exit.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Collection
from pathlib import Path
from typing import Literal

import typer
from rich.console import Console
from rich.markup import escape

err_console = Console(stderr=True)

SEED_MAX = 2**32 - 1
"""Largest ``--seed`` (numpy's and torch's generators take it; seeds derived from it stay in
64 bits)."""
THREADS_MAX = 1024
"""Largest ``--threads`` / ``--workers``."""


def fail(message: str) -> typer.Exit:
    """Print a one-line error (whitespace runs, newlines included, become one space) and return
    the exit (code 2) to raise."""
    line = " ".join(message.split())
    err_console.print(f"[bold red]error:[/] {escape(line)}", highlight=False, soft_wrap=True)
    return typer.Exit(code=2)


def shown(value: object) -> str:
    """A value as a user typed it: text as is unless empty or spaced (then quoted)."""
    text = str(value)
    return repr(text) if not text or text != text.strip() or " " in text else text


def bad(option: str, value: object, reason: str) -> typer.Exit:
    """:func:`fail` with ``OPTION VALUE: reason``."""
    return fail(f"{option} {shown(value)}: {reason}")


def about(option: str, value: object, message: str) -> typer.Exit:
    """:func:`fail` with a library's one-line ``message`` about ``option``'s ``value``, which
    it names when the message does not already (a reader's ``PATH: reason`` becomes
    ``OPTION PATH: reason``)."""
    message = " ".join(message.split())
    if message.startswith(f"{option} ") or message.startswith(f"{option}:"):
        return fail(message)
    if message.startswith(f"{value}:"):
        return fail(f"{option} {message}")
    return bad(option, value, message)


def check_int(option: str, value: int, low: int, high: int) -> int:
    """``value`` in ``[low, high]``."""
    if value < low:
        raise bad(option, value, f"must be at least {low}")
    if value > high:
        raise bad(option, value, f"must be at most {high:,}")
    return value


def check_seed(option: str, value: int) -> int:
    """A seed in ``[0, SEED_MAX]``."""
    return check_int(option, value, 0, SEED_MAX)


def check_float(
    option: str, value: float, high: float, low: float = 0.0, *, low_inclusive: bool = False
) -> float:
    """A finite ``value`` above ``low`` (or at it when ``low_inclusive``) and at most ``high``."""
    if not math.isfinite(value):
        raise bad(option, value, "must be a finite number")
    if value < low or (value == low and not low_inclusive):
        raise bad(option, value, f"must be {'at least' if low_inclusive else 'above'} {low:g}")
    if value > high:
        raise bad(option, value, f"must be at most {high:g}")
    return value


def check_fraction(option: str, value: float) -> float:
    """A fraction strictly between 0 and 1."""
    if not (math.isfinite(value) and 0.0 < value < 1.0):
        raise bad(option, value, "must be a fraction in (0, 1)")
    return value


def check_choice(option: str, value: str, choices: Collection[str]) -> str:
    """One of ``choices``."""
    if value not in choices:
        raise bad(option, value, f"unknown; use one of {', '.join(choices)}")
    return value


def check_input(
    option: str,
    path: Path,
    *,
    kind: Literal["file", "any"] = "file",
    suffixes: Collection[str] = (),
) -> Path:
    """An existing, readable file (``kind="any"``: or folder) whose name ends in one of
    ``suffixes`` (any name when empty)."""
    if not path.exists():
        raise bad(option, path, "no such file" if kind == "file" else "no such file or folder")
    if path.is_dir():
        if kind == "file":
            raise bad(option, path, "is a folder, not a file")
        try:
            next(iter(os.scandir(path)), None)
        except OSError as exc:
            raise bad(option, path, f"cannot be read ({exc.strerror})") from None
        return path
    if suffixes and path.suffix.lower() not in suffixes:
        raise bad(option, path, f"must end in {' or '.join(suffixes)}")
    try:
        with path.open("rb") as fh:
            fh.read(1)
    except OSError as exc:
        raise bad(option, path, f"cannot be read ({exc.strerror})") from None
    return path


def check_output(
    option: str,
    path: Path,
    *,
    kind: Literal["file", "dir"],
    suffixes: Collection[str] = (),
) -> Path:
    """A destination that can be written: a folder (``kind="dir"``) or a file whose name ends in
    one of ``suffixes``; where it does not exist yet, its nearest existing parent is a folder
    that takes new files (probed with a temporary file, removed at once: permission bits do not
    stop root, a read-only file system or ``/proc`` does). Nothing is created at ``path``."""
    if kind == "file":
        if suffixes and path.suffix.lower() not in suffixes:
            raise bad(option, path, f"must end in {' or '.join(suffixes)}")
        if path.is_dir():
            raise bad(option, path, "is a folder; give a file name")
    elif path.exists() and not path.is_dir():
        raise bad(option, path, "exists and is not a folder")
    parent = path if path.is_dir() else path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise bad(option, path, f"{parent} is a file, not a folder")
    try:
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as exc:
        raise bad(option, path, f"cannot write in {parent} ({exc.strerror})") from None
    return path


def _usage_line(exc: typer.TyperException) -> str:
    """Typer's message, with a bad parameter put as ``--option VALUE: reason``."""
    if isinstance(exc, typer.BadParameter) and exc.param is not None:
        from pydantic import ValidationError

        cause = exc.__cause__
        option = next((o for o in exc.param.opts if o.startswith("--")), None)
        if option is None:
            option = (exc.param.name or "").upper()
        if isinstance(cause, ValidationError) and cause.errors():
            value = cause.errors()[0].get("input")
            return f"{option} {shown(value)}: {exc.message}"
    return exc.format_message()


def run_app(app: typer.Typer, argv: list[str] | None, prog_name: str) -> int:
    """Run a typer app in-process; returns its exit code (0 success, 1 aborted, 2 bad input).

    Usage errors (unknown flag, bad value: typer's own exceptions) become one line. Other
    exceptions are bugs and propagate: commands turn the library's bad-input errors into
    :func:`fail` themselves.
    """
    try:
        rc = app(args=argv, prog_name=prog_name, standalone_mode=False)
        if isinstance(rc, int):
            return rc
    except typer.Exit as exc:
        return int(exc.exit_code)
    except typer.Abort:
        err_console.print("aborted")
        return 1
    except typer.TyperException as exc:
        fail(_usage_line(exc))
        return int(getattr(exc, "exit_code", 2))
    return 0


DensityOption = str | tuple[tuple[float, float], ...]
"""One ``--density`` as :meth:`~socialrow.envs.EnvConfig.build` takes it: a preset, a number or
a ramp ``"60-150"`` as text, or the ``(t_s, veh/km)`` points of ``0:60/20:150/40:80``."""


def density_option(text: str) -> DensityOption:
    """One density as typed on the command line, in the form ``EnvConfig.build(density=…)``
    takes: a preset (``low``), a number (``80``) or a ramp (``60-150``, ``low-high``) stays text;
    explicit points ``T:V/T:V/…`` (``t_s:veh/km``, ``/`` between points, times increasing from
    0) become ``(t_s, veh/km)`` pairs.

    Raises:
        ValueError: a malformed density (one line naming what is wrong).
    """
    from socialrow.envs.densities import DENSITY_PRESETS, parse_density

    text = text.strip()
    if ":" not in text and "/" not in text:
        parse_density(text)
        return text
    points: list[tuple[float, float]] = []
    for point in text.split("/"):
        t_text, sep, v_text = point.strip().partition(":")
        try:
            if not sep:
                raise ValueError
            t_s = float(t_text)
            key = v_text.strip().lower()
            v = DENSITY_PRESETS[key] if key in DENSITY_PRESETS else float(key)
        except ValueError:
            raise ValueError(
                f"density point {point.strip()!r} is not T:V (seconds:veh/km); write a schedule "
                "as 0:60/20:150/40:80"
            ) from None
        points.append((t_s, v))
    parse_density(points)  # start at 0, times increasing, densities positive
    return tuple(points)


def check_density(option: str, text: str) -> DensityOption:
    """One density (:func:`density_option`), or the one-line exit naming ``option`` and it."""
    try:
        return density_option(text)
    except ValueError as exc:
        raise bad(option, text, str(exc)) from None


def check_scenario(option: str, name: str) -> str:
    """A scenario name (:data:`socialrow.envs.scenarios.SCENARIOS`)."""
    from socialrow.envs.scenarios import check_scenario as known

    try:
        return known(name)
    except ValueError as exc:
        raise bad(option, name, str(exc)) from None
