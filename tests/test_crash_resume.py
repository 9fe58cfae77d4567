"""Crash tests: resumable commands killed with SIGKILL at random moments, resumed after each.

Each test runs the command once uninterrupted for reference, then 20 times killed (the whole
process group, as a crash or the OOM killer would) and resumed into one --out: a third of the
kills land during a journal write (the journal's fault-injection hook pauses in the middle of
each line, and the kill comes while the line is torn), the rest at a uniformly random moment of
a run. At the end every journal line parses, no record appears twice, and the summaries are
byte-identical to the uninterrupted run's.
"""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from socialrow.journal import TEAR_ENV

KILLS = 20
MID_WRITE_EVERY = 3  # every third kill is timed to land during a journal write
RUNNER = Path(__file__).with_name("forking_runner.py")


class Runner:
    """Child processes of :mod:`forking_runner` (socialrow imported once, forked per run)."""

    def __init__(self, log: Path) -> None:
        self.log = log
        self.server = subprocess.Popen(
            [sys.executable, str(RUNNER)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env={**os.environ, "MPLBACKEND": "Agg"},
            text=True,
        )

    def ask(self, request: dict[str, object]) -> dict[str, int | None]:
        """Send one request, return its answer."""
        assert self.server.stdin is not None and self.server.stdout is not None
        self.server.stdin.write(json.dumps(request) + "\n")
        self.server.stdin.flush()
        answer: dict[str, int | None] = json.loads(self.server.stdout.readline())
        return answer

    def start(self, argv: list[str], tear_s: float | None = None) -> int:
        env = {TEAR_ENV: "" if tear_s is None else str(tear_s)}
        pid = self.ask({"run": argv, "env": env, "log": str(self.log)})["pid"]
        assert pid is not None
        return pid

    def poll(self, pid: int) -> int | None:
        return self.ask({"poll": pid})["status"]

    def wait(self, pid: int, timeout_s: float) -> int | None:
        """The exit code once ``pid`` ends, or None if it still runs after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while (status := self.poll(pid)) is None and time.monotonic() < deadline:
            time.sleep(0.005)
        return status

    def finish(self, argv: list[str]) -> None:
        status = self.wait(self.start(argv), 600.0)
        assert status == 0, self.log.read_text()[-3000:]

    def kill(self, pid: int) -> None:
        """SIGKILL the child and its process group (a child killed right after the fork may
        not have made its group yet), then reap it."""
        for send in (os.kill, os.killpg):
            try:
                send(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.ask({"wait": pid})

    def close(self) -> None:
        assert self.server.stdin is not None
        self.server.stdin.close()
        self.server.wait(timeout=60)


def torn(path: Path) -> bool:
    """Whether the journal's last line is being written (no newline yet)."""
    try:
        with path.open("rb") as fh:
            fh.seek(-1, os.SEEK_END)
            return fh.read(1) != b"\n"
    except (FileNotFoundError, OSError):
        return False


def whole_lines(path: Path) -> int:
    """Complete lines in the journal (0 when it does not exist yet)."""
    try:
        return path.read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def crash_and_resume(
    argv: list[str], out: Path, journal: str, summaries: list[str], reference: Path
) -> dict[str, int]:
    """Run ``argv`` (whose --out is ``out``) until it has been killed KILLS times, then to the end.

    Random kills come once 0 or 1 more records are written, at a uniform moment of the time the
    reference run took per record, so that each finds work left to interrupt.

    Returns:
        Counts: ``mid_write`` (kills while the journal's last line was torn), ``random``
        (kills at a random moment), ``finished`` (runs that ended before their kill came).
    """
    runner = Runner(out.parent / f"{out.name}.log")
    counts = {"mid_write": 0, "random": 0, "finished": 0}
    path = out / journal
    try:
        # The reference run, in the runner itself: the children inherit what it warmed up.
        here = runner.ask({"here": [*argv[:-1], str(reference)], "log": str(runner.log)})
        assert here["status"] == 0, runner.log.read_text()[-3000:]
        # How long a child takes to start and then to write a record, measured on a copy.
        probe = out.parent / f"{out.name}.probe"
        started = time.monotonic()
        pid = runner.start([*argv[:-1], str(probe)])
        while runner.poll(pid) is None and not (probe / journal).exists():
            time.sleep(0.002)
        startup_s = time.monotonic() - started
        assert runner.wait(pid, 600.0) == 0, runner.log.read_text()[-3000:]
        records = len((reference / journal).read_text(encoding="utf-8").splitlines()) - 1
        per_record_s = (time.monotonic() - started - startup_s) / max(records, 1)
        assert (probe / summaries[0]).read_bytes() == (reference / summaries[0]).read_bytes()
        rng = np.random.default_rng(0)
        for round_no in range(3 * KILLS):
            if counts["mid_write"] + counts["random"] == KILLS:
                break
            if round_no % MID_WRITE_EVERY == 0:
                pid = runner.start(argv, tear_s=0.2)
                deadline = time.monotonic() + startup_s + (records + 5) * per_record_s + 30
                ended = False
                while not torn(path) and time.monotonic() < deadline:
                    if runner.poll(pid) is not None:
                        ended = True
                        break
                    time.sleep(0.001)
                if ended:
                    counts["finished"] += 1
                    continue
                landed = torn(path)
                runner.kill(pid)
                counts["mid_write" if landed else "finished"] += 1
            else:
                # Let 0 or 1 more record be written, then kill at a uniform moment of the next
                # record's time: each kill interrupts a different stage of the work (startup,
                # a run in progress, the summaries), and the work is not used up too soon.
                target = whole_lines(path) + int(rng.integers(0, 2))
                pid = runner.start(argv)
                deadline = time.monotonic() + startup_s + (records + 5) * per_record_s + 30
                status = None
                while whole_lines(path) < target and time.monotonic() < deadline:
                    if (status := runner.poll(pid)) is not None:
                        break
                    time.sleep(0.002)
                if status is None and runner.wait(pid, rng.uniform(0.0, per_record_s)) is None:
                    runner.kill(pid)
                    counts["random"] += 1
                else:
                    counts["finished"] += 1
        runner.finish(argv)
    finally:
        runner.close()
    lines = path.read_text(encoding="utf-8").splitlines()
    entries = [json.loads(line) for line in lines]  # every line parses
    keys = [entry["key"] for entry in entries[1:]]
    assert "journal" in entries[0]
    assert len(keys) == len(set(keys)), "a record appears twice"
    reference_lines = (reference / journal).read_text(encoding="utf-8").splitlines()
    assert sorted(keys) == sorted(json.loads(line)["key"] for line in reference_lines[1:])
    for name in summaries:
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name
    return counts


def test_evaluate_survives_sigkill_at_random_moments(tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = [
        "evaluate",
        *("--agent", "idm", "--agent", "aggressive", "--each", "--density", "low,medium"),
        *("--episodes", "10", "--duration", "1", "--seed", "3"),
        "--out",
        str(out),
    ]
    counts = crash_and_resume(
        argv, out, "episodes.jsonl", ["summary.csv", "summary.json", "summary.md"], tmp_path / "ref"
    )
    assert counts["mid_write"] >= 5 and counts["random"] >= 5, counts


def _synthetic_dataset(path: Path) -> Path:
    spec = importlib.util.spec_from_file_location(
        "intention_conftest", Path(__file__).parent / "intention" / "conftest.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    from socialrow.intention.dataset import make_dataset

    windows = module.synthetic_windows(20, steps=10, episodes=10)
    metadata = {"source": "synthetic", "layout": {"lookback_steps": 10, "dt_s": 0.1}}
    return make_dataset(windows, seed=0, metadata=metadata).save(path)


@pytest.mark.filterwarnings("ignore")
def test_intention_evaluate_survives_sigkill_at_random_moments(tmp_path: Path) -> None:
    data = _synthetic_dataset(tmp_path / "data.parquet")
    out = tmp_path / "run"
    argv = [
        *("intention", "evaluate", str(data), "--models", "hmm-bf,lstm-rnn"),
        *("--seeds", "0,1,2,3,4,5,6,7,8,9,10,11", "--max-epochs", "1", "--batch-size", "16"),
        "--out",
        str(out),
    ]
    # runs.csv holds each run's training time; the tables are what must not change
    counts = crash_and_resume(
        argv, out, "runs.jsonl", ["table3.csv", "table3.md"], tmp_path / "ref"
    )
    assert counts["mid_write"] >= 5 and counts["random"] >= 5, counts
