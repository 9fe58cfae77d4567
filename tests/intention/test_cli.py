"""``socialrow intention …`` in-process: the commands run, bad input exits 2 with one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import synthetic_windows
from typer.testing import CliRunner

from socialrow.intention.cli import app, main
from socialrow.intention.dataset import IntentionDataset, make_dataset

runner = CliRunner()


@pytest.fixture
def data(tmp_path: Path) -> Path:
    w = synthetic_windows(20, steps=10, episodes=10)
    ds = make_dataset(
        w, seed=0, metadata={"source": "synthetic", "layout": {"lookback_steps": 10, "dt_s": 0.1}}
    )
    return ds.save(tmp_path / "data.parquet")


def test_train_evaluate_sweep_info(data: Path, tmp_path: Path) -> None:
    ckpt = tmp_path / "m.pt"
    r = runner.invoke(
        app,
        [
            "train",
            str(data),
            "--out",
            str(ckpt),
            "--model",
            "lstm-rnn",
            "--max-epochs",
            "2",
            "--batch-size",
            "32",
        ],
    )
    assert r.exit_code == 0, r.output
    meta = json.loads(ckpt.with_suffix(".json").read_text())
    assert meta["training"]["command"].startswith("socialrow intention train ")
    assert meta["training"]["data"]["train_windows"] > 0
    out = tmp_path / "table"
    r = runner.invoke(
        app,
        [
            "evaluate",
            str(data),
            "--out",
            str(out),
            "--models",
            "hmm-bf,sta",
            "--seeds",
            "0",
            "--max-epochs",
            "1",
            "--lookback-s",
            "0.5",
        ],
    )
    assert r.exit_code == 0, r.output
    assert "HMM-BF" in (out / "table3.md").read_text()
    assert ",5," in (out / "runs.csv").read_text()  # the windows were cut to 5 steps
    assert (out / "confusion_sta.png").stat().st_size > 1000
    r = runner.invoke(
        app,
        [
            "sweep",
            str(data),
            "--out",
            str(out),
            "--model",
            "lstm-rnn",
            "--lookbacks",
            "0.5,1",
            "--seeds",
            "0",
            "--max-epochs",
            "1",
        ],
    )
    assert r.exit_code == 0, r.output
    assert (out / "lookback.png").exists()
    assert runner.invoke(app, ["info", str(ckpt)]).exit_code == 0
    r = runner.invoke(app, ["info", str(data)])
    assert r.exit_code == 0 and "synthetic" in r.output


def test_evaluate_resumes_from_its_journal(data: Path, tmp_path: Path) -> None:
    out = tmp_path / "t"
    argv = ["evaluate", str(data), "--out", str(out), "--models", "hmm-bf", "--seeds", "0,1"]
    assert runner.invoke(app, argv).exit_code == 0
    first = (out / "table3.md").read_text()
    assert len((out / "runs.jsonl").read_text().splitlines()) == 1 + 2  # header, two runs
    assert runner.invoke(app, argv).exit_code == 0  # nothing left to train
    assert len((out / "runs.jsonl").read_text().splitlines()) == 1 + 2
    assert (out / "table3.md").read_text() == first
    other = [*argv[:-1], "0,1,2"]
    assert runner.invoke(app, other).exit_code == 0  # only seed 2 is new
    assert len((out / "runs.jsonl").read_text().splitlines()) == 1 + 3


def test_dataset_from_the_env(tmp_path: Path) -> None:
    out = tmp_path / "env.parquet"
    r = runner.invoke(
        app,
        [
            "dataset",
            "--out",
            str(out),
            "--total-s",
            "6",
            "--episode-s",
            "3",
            "--density",
            "low,90",
            "--lookback-s",
            "1",
            "--horizon-s",
            "1",
        ],
    )
    assert r.exit_code == 0, r.output
    ds = IntentionDataset.load(out)
    assert ds.metadata["config"]["densities"] == ["low", 90.0]


@pytest.mark.parametrize(
    "argv",
    [
        ["train", "missing.parquet", "--out", "m.pt"],
        ["evaluate", "{data}", "--out", "o", "--models", "svm"],
        ["evaluate", "{data}", "--out", "o", "--seeds", "a,b"],
        ["train", "{data}", "--out", "m.pth"],
        ["train", "{data}", "--out", "m.pt", "--model", "hmm-bf"],
        ["dataset", "--out", "x.parquet", "--source", "carla"],
        ["dataset", "--out", "x.parquet", "--density", "rush-hour"],
        ["dataset", "--out", "x.parquet", "--lookback-s", "0.25"],
        ["sweep", "{data}", "--out", "o", "--lookbacks", "9", "--model", "lstm-rnn"],
        ["info", "nothing.pt"],
        ["evaluate", "{data}", "--out", "o", "--lookback-s", "0.55"],
        ["train", "{data}", "--out", "m.pt", "--threads", "0"],
    ],
)
def test_bad_input_exits_2_with_one_line(
    argv: list[str], data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [a.replace("{data}", str(data)) for a in argv]
    argv = [str(tmp_path / a) if a in ("m.pt", "m.pth", "o", "x.parquet") else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "Traceback" not in err
    assert len(err.splitlines()) == 1, err
