"""Every option of every command refuses bad values before any work starts (issue 19).

One table: for each command and option, values that are zero, negative, not numbers, huge, an
unknown name, a missing or unreadable (garbage) path, or an ``--out`` that cannot be written
(under a file, or under ``/proc``: tests run as root, so permission bits would not stop them).
Each must end with exit code 2, exactly one non-empty stderr line naming the option, no
traceback, and the workspace (sentinel outputs included) byte for byte as it was. The library
calls that do the work are replaced by tripwires, so a case that got past validation fails
instead of simulating or training.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from socialrow.cli import main

RECORDING = Path(__file__).resolve().parent / "data" / "ngsim_i80_pairs_cut.parquet"
HUGE = "1000000000000"
COUNTS = ["0", "-1", "x", "2.5", HUGE]  # a count of at least 1
SIZES = ["-1", "x", HUGE]  # a count that may be 0
SEEDS = ["-1", "x", "1.5", "4294967296"]
THREADS = ["0", "-1", "x", "100000"]
SECONDS = ["0", "-1", "x", "nan", "inf", "1e12"]
SCENARIOS = ["nope", "", "Highway"]
SCHEDULES = ["150-", "60-x", "0:60/20:100/10:80", "5:60/20:100", "0:60/20:-5", "0:60/x", "60-5000"]
"""Malformed density schedules (and one no road holds)."""


def _case(argv: list[str], option: str, value: str | None = None) -> object:
    args = [*argv, option] if value is None else [*argv, option, value]
    return pytest.param(args, option, id=" ".join(a for a in args if a))


def _cases(argv: list[str], option: str, values: list[str]) -> list[object]:
    return [_case(argv, option, v) for v in values]


def _flag_cases(argv: list[str], *flags: str) -> list[object]:
    """A flag given a value (``--quick=1``) is a usage error naming it."""
    return [
        pytest.param([*argv, f"{flag}=1"], flag, id=f"{' '.join(argv)} {flag}=1") for flag in flags
    ]


OUT_DIRS = ["@file", "@file/sub", "/proc/socialrow-x"]
"""Folders that cannot be ``--out``: a file, a folder under a file, a place no file can go."""

EVALUATE = ["evaluate", "--episodes", "1", "--duration", "3", "--out", "@out"]
EVALUATE_CASES = [
    *_cases(
        EVALUATE,
        "--agent",
        ["nobody", "idm=0", "idm=-1", "idm=x", "idm=100000", "", "@garbage_pt", "@missing_pt"],
    ),
    *_cases(
        EVALUATE,
        "--density",
        ["0", "-5", "0.1", "1000", "1e309", "nan", "inf", "jam", "", ",", "low,jam"],
    ),
    *_cases(EVALUATE, "--episodes", COUNTS),
    *_cases(EVALUATE, "--seed", SEEDS),
    *_cases(EVALUATE, "--workers", THREADS),
    *_cases(EVALUATE, "--duration", SECONDS),
    *_cases(EVALUATE, "--engine", ["carla", ""]),
    *_cases(EVALUATE, "--scenario", SCENARIOS),
    *_cases(EVALUATE, "--density", SCHEDULES),
    *_cases([*EVALUATE, "--engine", "vectorized"], "--density", ["60-150"]),
    *_cases(EVALUATE, "--lanes", ["0", "-1", "x", "13", "1e9"]),
    *_cases(EVALUATE, "--lane-width", ["0", "1.5", "-4", "x", "nan", "inf", "11"]),
    *_cases(EVALUATE, "--out", OUT_DIRS),
    *_cases(EVALUATE, "--backend", ["carla", "Ray", ""]),
    *_cases(EVALUATE, "--address", ["auto", "ray://host:10001"]),  # without --backend ray
    *_cases([*EVALUATE, "--backend", "ray"], "--address", ["", "nowhere", "ray://host:0"]),
    *_flag_cases(EVALUATE, "--each"),
    *_cases(EVALUATE, "--record", [*SIZES, "2.5"]),
    pytest.param(
        ["evaluate", "--episodes", "1", "--duration", "3", "--record", "1"],
        "--record",
        id="evaluate --record 1 without --out",
    ),
]

SCORE = ["score", "@recording", "--out", "@scores_csv"]
FILE_OUTS = ["@scores_txt", "@out", "@file/sub.csv", "/proc/socialrow-x.csv"]
SCORE_CASES = [
    pytest.param(["score", "@missing_csv"], "FILES", id="score missing"),
    pytest.param(["score", "@garbage_parquet"], "FILES", id="score garbage.parquet"),
    pytest.param(["score", "@garbage_txt"], "FILES", id="score garbage.txt"),
    pytest.param(["score"], "FILES", id="score no file"),
    *_cases(SCORE, "--format", ["hd", "HIGHD", ""]),
    *_cases(SCORE, "--columns", ["car", "=x", "a="]),
    *_cases(SCORE, "--units", ["km", ""]),
    *_cases(SCORE, "--density", ["-1", "x", "nan", "inf", "1e9"]),
    *_cases(SCORE, "--out", FILE_OUTS),
    *_cases(SCORE, "--events", [*FILE_OUTS, "@scores_csv"]),
    *_cases(SCORE, "--frame-rate", ["0", "-25", "x", "nan", "inf", "1e9"]),
    *_cases(SCORE, "--types", ["tractor", "", ",", "car,plane", "static"]),
    *_cases(SCORE, "--lanes", ["lanelets", "", "MAP", "clustered"]),
    *_cases(SCORE, "--map", ["@missing_osm", "@garbage_txt", "@out", ""]),
    *_cases(SCORE, "--map", ["@garbage_osm"]),  # read with the recording: one line still
    *_cases(SCORE, "--summary", [*FILE_OUTS, "@scores_csv"]),  # the --out file too
    *_cases([*SCORE, "--events", "@events_json"], "--summary", ["@events_json"]),
]

AGENTS_CASES = [
    pytest.param(["agents", "--bogus"], "--bogus", id="agents --bogus"),
    pytest.param(["agents", "extra"], "extra", id="agents extra"),
]

DATASET = [
    *("intention", "dataset", "--out", "@out_parquet", "--total-s", "6", "--episode-s", "3"),
    *("--lookback-s", "1", "--horizon-s", "1"),
]
NGSIM = [*DATASET, "--source", "ngsim-us101"]
WINDOWS = ["0", "-1", "x", "0.25", "nan", "1e9"]
DATASET_CASES = [
    *_cases(DATASET, "--out", ["@out", "@out_txt", "@file/sub.parquet", "/proc/x.parquet"]),
    *_cases(DATASET, "--source", ["carla", ""]),
    *_cases(NGSIM, "--data", ["@missing_tgz", "@garbage_txt"]),
    pytest.param(NGSIM, "--data", id="dataset ngsim without --data"),
    *_cases(DATASET, "--data", ["@garbage_txt"]),  # --source env reads no file
    *_cases(DATASET, "--total-s", SECONDS),
    pytest.param([*DATASET, "--total-s", "90000"], "--total-s", id="dataset 30,000 episodes"),
    *_cases(DATASET, "--episode-s", [*SECONDS, "2"]),
    *_cases(DATASET, "--density", ["0", "-3", "jam", "1000", "0.1", "nan", ""]),
    *_cases(DATASET, "--seed", SEEDS),
    *_cases(DATASET, "--lookback-s", WINDOWS),
    *_cases(DATASET, "--horizon-s", WINDOWS),
    *_cases(DATASET, "--stride-s", WINDOWS),
    *_cases(DATASET, "--test-fraction", ["0", "1", "-0.5", "1.5", "x", "nan"]),
    *_cases(DATASET, "--engine", ["carla", ""]),
    *_cases(DATASET, "--scenario", SCENARIOS),
    *_cases(DATASET, "--density", SCHEDULES),
]

TRAINING_OPTIONS = [
    ("--max-epochs", COUNTS),
    ("--batch-size", COUNTS),
    ("--max-train-windows", SIZES),
    ("--threads", THREADS),
]
LOOKBACK = ["0", "-1", "x", "0.55", "2", "99", "nan", "inf"]  # the dataset holds 1 s


def _data_cases(command: str, argv: list[str], label: str) -> list[object]:
    return [
        pytest.param(
            ["intention", command, path, *argv[3:]], label, id=f"intention {command} {path}"
        )
        for path in ("@missing_parquet", "@garbage_parquet", "@garbage_txt", "@out")
    ]


INTENTION_TRAIN = ["intention", "train", "@data", "--out", "@out_pt"]
INTENTION_TRAIN_CASES = [
    *_data_cases("train", INTENTION_TRAIN, "DATA"),
    *_cases(INTENTION_TRAIN, "--out", ["@out_pth", "@dir_pt", "@file/sub/m.pt", "/proc/m.pt"]),
    *_cases(INTENTION_TRAIN, "--model", ["svm", "hmm-bf", ""]),
    *_cases(INTENTION_TRAIN, "--seed", SEEDS),
    *(c for option, values in TRAINING_OPTIONS for c in _cases(INTENTION_TRAIN, option, values)),
    *_cases(INTENTION_TRAIN, "--lookback-s", LOOKBACK),
]

INTENTION_EVALUATE = ["intention", "evaluate", "@data", "--out", "@out"]
SEED_LISTS = ["a,b", "-1", "", ",", "4294967296", "0,0", "1.5", "nan"]
INTENTION_EVALUATE_CASES = [
    *_data_cases("evaluate", INTENTION_EVALUATE, "DATA"),
    *_cases(INTENTION_EVALUATE, "--out", OUT_DIRS),
    *_cases(INTENTION_EVALUATE, "--models", ["svm", "", ",", "sta,svm", "sta,sta"]),
    *_cases(INTENTION_EVALUATE, "--seeds", SEED_LISTS),
    *(c for option, values in TRAINING_OPTIONS for c in _cases(INTENTION_EVALUATE, option, values)),
    *_cases(INTENTION_EVALUATE, "--lookback-s", LOOKBACK),
]

SWEEP = ["intention", "sweep", "@data", "--out", "@out"]
SWEEP_CASES = [
    *_data_cases("sweep", SWEEP, "DATA"),
    *_cases(SWEEP, "--out", OUT_DIRS),
    *_cases(SWEEP, "--lookbacks", ["x", "", "0", "-1", "9", "0.55", "nan", "1e9", "0.5,x"]),
    *_cases(SWEEP, "--model", ["svm", ""]),
    *_cases(SWEEP, "--seeds", SEED_LISTS),
    *(c for option, values in TRAINING_OPTIONS for c in _cases(SWEEP, option, values)),
]

INFO_CASES = [
    *(
        pytest.param(["intention", "info", path], "PATH", id=f"intention info {path}")
        for path in (
            "@missing_pt",
            "@missing_parquet",
            "@garbage_pt",
            "@fake_pt",
            "@garbage_parquet",
            "@garbage_txt",
            "@out",
        )
    ),
    pytest.param(["intention", "info"], "PATH", id="intention info no path"),
]


def _sfhldm_cases(variant: str, few: bool) -> list[object]:
    """``train sf-hldm*``; ``few``: one bad value per option (the variants share a command)."""
    argv = ["train", variant, "--quick", "--out", "@out"]

    def cases(option: str, values: list[str]) -> list[object]:
        return _cases(argv, option, values[-1:] if few else values)

    return [
        *cases("--density", ["0", "-1", "jam", "1000", "nan", "", "0.1", *SCHEDULES, "60-150"]),
        *cases("--scenario", SCENARIOS),
        *cases("--steps", SIZES),
        *cases("--generations", SIZES),
        *cases("--population", ["1", *COUNTS]),
        *cases("--fitness-episodes", COUNTS),
        *cases("--seed", SEEDS),
        *cases("--agents", [*COUNTS, "100000"]),
        *cases("--ga-workers", ["-1", "x", "1000000"]),
        *cases("--backend", ["carla", ""]),
        *cases("--address", ["auto"]),  # without --backend ray
        *_cases([*argv, "--backend", "ray"], "--address", ["nowhere"][-1:]),
        *cases("--erl-period", SIZES),
        *cases("--intention", ["@missing_pt", "@garbage_pt", "@garbage_txt", "@fake_pt"]),
        *cases("--threads", THREADS),
        *cases("--out", [*OUT_DIRS, "@run"]),  # @run holds a last.pt: needs --resume
        pytest.param(
            ["train", variant, "--quick", "--out", "@run", "--resume"],
            "--resume",
            id=f"train {variant} --resume garbage last.pt",
        ),
        *_flag_cases(argv, "--quick", "--resume"),
    ]


def _baseline_cases(algo: str, demos: bool, few: bool) -> list[object]:
    """``train <baseline>``; ``few``: one bad value per option (as for ``_sfhldm_cases``)."""
    argv = ["train", algo, "--quick", "--out", "@out"]

    def cases(option: str, values: list[str]) -> list[object]:
        return _cases(argv, option, values[-1:] if few else values)

    found = [
        *cases("--density", ["0", "-1", "jam", "1000", "nan", "", "0.1", *SCHEDULES, "60-150"]),
        *cases("--scenario", SCENARIOS),
        *cases("--steps", SIZES),
        *cases("--seed", SEEDS),
        *cases("--out", OUT_DIRS),
        pytest.param([*argv, "--resume"], "--resume", id=f"train {algo} --resume nothing"),
        pytest.param(
            ["train", algo, "--quick", "--out", "@run", "--resume"],
            "--resume",
            id=f"train {algo} --resume garbage checkpoint",
        ),
        *cases("--eval-every", COUNTS),
        *cases("--checkpoint-every", COUNTS),
        *cases("--threads", THREADS),
        *_flag_cases(argv, "--quick", "--resume", "--tensorboard", "--no-tensorboard"),
    ]
    if demos:
        found += [*cases("--demo-steps", COUNTS), *cases("--pretrain-updates", SIZES)]
    return found


TRAIN_CASES = [
    *_sfhldm_cases("sf-hldm", few=False),
    *_sfhldm_cases("sf-hldm-s", few=True),
    *_sfhldm_cases("sf-hldm-e", few=True),
    *_baseline_cases("ddqn", demos=False, few=False),
    *_baseline_cases("dueling-dqn", demos=False, few=True),
    *_baseline_cases("dqfd", demos=True, few=False),
    *_baseline_cases("bc-d3qn", demos=True, few=True),
]

CASES = [
    *EVALUATE_CASES,
    *SCORE_CASES,
    *AGENTS_CASES,
    *DATASET_CASES,
    *INTENTION_TRAIN_CASES,
    *INTENTION_EVALUATE_CASES,
    *SWEEP_CASES,
    *INFO_CASES,
    *TRAIN_CASES,
]


def _dataset(path: Path) -> None:
    """A small valid intention dataset: 1 s windows (10 steps), all classes in both splits."""
    from socialrow.intention.dataset import Windows, make_dataset
    from socialrow.intention.features import EGO_DIM, N_REGIONS, REGION_DIM

    rng = np.random.default_rng(0)
    n, steps = 60, 10
    windows = Windows(
        regions=rng.normal(size=(n, steps, N_REGIONS, REGION_DIM)).astype(np.float32),
        ego=rng.normal(size=(n, steps, EGO_DIM)).astype(np.float32),
        label=np.tile(np.arange(3), n // 3),
        episode=np.arange(n) % 10,
        track=np.arange(n),
        end_step=np.full(n, steps - 1),
        density_veh_km=np.full(n, 100.0),
    )
    meta = {"source": "synthetic", "layout": {"lookback_steps": steps, "dt_s": 0.1}}
    make_dataset(windows, seed=0, metadata=meta).save(path)


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """Inputs good and bad, and sentinel outputs a refused command must leave as they are."""
    from socialrow.intention.train import CHECKPOINT_FORMAT

    root = tmp_path_factory.mktemp("bad-values")
    garbage = b"not a table, not a checkpoint\n"
    _dataset(root / "data.parquet")
    for name in ("garbage.parquet", "garbage.pt", "garbage.txt", "garbage.osm", "fake.pt", "file"):
        (root / name).write_bytes(garbage)
    (root / "fake.json").write_text(
        json.dumps({"format_version": CHECKPOINT_FORMAT, "kind": "sta", "config": {}})
    )
    (root / "out").mkdir()
    for name in ("keep.txt", "summary.csv", "config.json", "table3.md", "lookback.csv"):
        (root / "out" / name).write_text(f"sentinel {name}\n")
    for name in ("out.parquet", "out.pt", "scores.csv", "events.json"):
        (root / name).write_text(f"sentinel {name}\n")
    (root / "dir.pt").mkdir()
    (root / "run" / "checkpoints").mkdir(parents=True)
    (root / "run" / "last.pt").write_bytes(garbage)
    (root / "run" / "checkpoints" / "step_80.pt").write_bytes(garbage)
    paths = {
        "data": "data.parquet",
        "garbage_parquet": "garbage.parquet",
        "garbage_pt": "garbage.pt",
        "garbage_txt": "garbage.txt",
        "garbage_osm": "garbage.osm",
        "missing_osm": "missing.osm",
        "events_json": "events.json",
        "fake_pt": "fake.pt",
        "file": "file",
        "out": "out",
        "out_parquet": "out.parquet",
        "out_txt": "out.txt",
        "out_pt": "out.pt",
        "out_pth": "out.pth",
        "dir_pt": "dir.pt",
        "run": "run",
        "scores_csv": "scores.csv",
        "scores_txt": "scores.txt",
        "missing_pt": "missing.pt",
        "missing_parquet": "missing.parquet",
        "missing_csv": "missing.csv",
        "missing_tgz": "missing.tar.gz",
    }
    return {"root": str(root), **{k: str(root / v) for k, v in paths.items()}}


def _resolve(arg: str, workspace: dict[str, str]) -> str:
    """``@name[/rest]`` → that workspace path (``@recording``: the test recording)."""
    if not arg.startswith("@"):
        return arg
    name, slash, rest = arg[1:].partition("/")
    base = str(RECORDING) if name == "recording" else workspace[name]
    return base + slash + rest


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its bytes (None for a folder)."""
    return {
        str(p.relative_to(root)): None if p.is_dir() else p.read_bytes()
        for p in sorted(root.rglob("*"))
    }


@pytest.fixture
def tripwires(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """The calls that do the work (simulate, train, evaluate) fail the test if reached."""

    def reached(*args: object, **kwargs: object) -> None:
        raise AssertionError("work started before every option was checked")

    for module, name in (
        ("socialrow.evaluate", "evaluate"),
        ("socialrow.intention.dataset", "build_dataset"),
        ("socialrow.intention.train", "train"),
        ("socialrow.intention.evaluate", "intention_table"),
        ("socialrow.intention.evaluate", "lookback_sweep"),
        ("socialrow.agents.sfhldm.train", "train"),
        ("socialrow.agents.baselines.training", "train"),
    ):
        monkeypatch.setattr(importlib.import_module(module), name, reached)
    yield


@pytest.mark.parametrize(("argv", "option"), CASES)
def test_bad_value_is_one_line_and_writes_nothing(
    argv: list[str],
    option: str,
    workspace: dict[str, str],
    tripwires: None,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    root = Path(workspace["root"])
    monkeypatch.chdir(root)  # default outputs (runs/<name>) would land here, and be seen
    argv = [_resolve(a, workspace) for a in argv]
    before = _snapshot(root)
    rc = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2, err
    assert "Traceback" not in err
    assert len(lines) == 1, err
    assert lines[0].startswith("error: "), err
    assert option.lower() in lines[0].lower(), err
    assert _snapshot(root) == before
