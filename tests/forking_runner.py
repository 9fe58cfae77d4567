"""A pre-imported ``socialrow`` that forks one child process per command (for crash tests).

Importing socialrow's CLI (torch, highway-env, scipy, …) takes seconds; a crash test that kills
and resumes a command twenty times would spend nearly all its time starting Python. This
process imports the CLI once, then reads commands on stdin, one JSON line each, and answers one
JSON line on stdout:

* ``{"run": [argv...], "env": {...}, "log": "path"}`` → ``{"pid": N}``: fork a child that sets
  the environment variables, starts a session of its own (so that a kill of its process group
  takes any worker it spawns), sends its output to ``log`` and runs ``socialrow.cli.main(argv)``;
* ``{"poll": N}`` → ``{"status": null}`` while child N runs, else its exit code (−signal when
  killed);
* ``{"wait": N}`` → ``{"status": ...}`` once it has ended;
* ``{"here": [argv...], "log": "path"}`` → ``{"status": ...}``: run the command in this process
  (the reference run): the lazy imports and first-call caches it fills are then inherited by
  every child, which starts in milliseconds instead of seconds.

The test kills a child with ``os.killpg(pid, SIGKILL)`` itself: the same signal as a crash.
"""

from __future__ import annotations

import json
import os
import sys

from socialrow.cli import main


def _status(raw: int) -> int:
    return -os.WTERMSIG(raw) if os.WIFSIGNALED(raw) else os.WEXITSTATUS(raw)


def serve() -> None:
    for line in sys.stdin:
        request = json.loads(line)
        if "run" in request:
            pid = os.fork()
            if pid == 0:  # the child: never returns into this loop
                code = 1
                try:
                    os.setsid()
                    os.environ.update(request.get("env", {}))
                    fd = os.open(request["log"], os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
                    os.dup2(fd, 1)
                    os.dup2(fd, 2)
                    devnull = os.open(os.devnull, os.O_RDONLY)
                    os.dup2(devnull, 0)
                    code = main(list(request["run"]))
                finally:
                    sys.stdout.flush()
                    sys.stderr.flush()
                    os._exit(code)
            answer: dict[str, int | None] = {"pid": pid}
        elif "here" in request:
            saved = os.dup(1), os.dup(2)
            fd = os.open(request["log"], os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
            sys.stdout.flush()
            os.dup2(fd, 1)
            os.dup2(fd, 2)
            try:
                status = main(list(request["here"]))
            finally:
                sys.stdout.flush()
                sys.stderr.flush()
                os.dup2(saved[0], 1)
                os.dup2(saved[1], 2)
                os.close(fd)
            answer = {"status": status}
        elif "poll" in request:
            done, raw = os.waitpid(request["poll"], os.WNOHANG)
            answer = {"status": _status(raw) if done else None}
        else:
            _, raw = os.waitpid(request["wait"], 0)
            answer = {"status": _status(raw)}
        sys.stdout.write(json.dumps(answer) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    serve()
