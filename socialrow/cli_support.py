"""What every ``socialrow`` command-line app shares: the one-line error and the in-process runner.

Bad input ends with ``error: <reason>`` on one stderr line and exit code 2, never a traceback;
the reason is printed as typed (rich markup escaped, so ``[s]`` or a path with brackets stays).
"""

from __future__ import annotations

import typer
from rich.console import Console
from rich.markup import escape

err_console = Console(stderr=True)


def fail(message: str) -> typer.Exit:
    """Print a one-line error and return the exit (code 2) to raise."""
    err_console.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    return typer.Exit(code=2)


def run_app(app: typer.Typer, argv: list[str] | None, prog_name: str) -> int:
    """Run a typer app in-process; returns its exit code (0 success, 1 aborted, 2 bad input).

    Usage errors (unknown flag, bad value: typer's own click exceptions) become one line.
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
        message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
        fail(" ".join(str(message).split()))
        return int(getattr(exc, "exit_code", 2))
    return 0
