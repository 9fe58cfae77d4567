"""``socialrow reproduce --quick --train``: every artefact, with real content, and a resume.

One run (about a minute and a half on two cores) trains the seven learned models with the
trainers' tiny budgets, evaluates them with idm, films one episode per model and density,
builds an intention dataset and Table III, then the tables, figures, ``results.md`` and
``report.html``; the tests read what it wrote.
"""

from __future__ import annotations

import csv
import json
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import matplotlib.image
import numpy as np
import pytest

from socialrow.cli import main
from socialrow.evaluate import TABLE_COLUMNS
from socialrow.report.reproduce import LEARNED_MODELS, ReproduceConfig, plan_stages
from socialrow.report.trace import load_trace

from .test_html import CHROMIUM, HEADER_RGB, _pixels, _screenshot
from .test_video import arow_pixels, has_content, read_frames

MODELS = (*LEARNED_MODELS, "idm")
DENSITIES = ("low", "medium", "high")
DRIVING = tuple(key for key, _ in TABLE_COLUMNS)


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reproduce") / "results"
    code = main(["reproduce", "--quick", "--train", "--episodes", "1", "--out", str(out)])
    assert code == 0
    return out


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_tables_have_their_rows_and_columns(run: Path) -> None:
    driving_columns = [f"{m}_{part}" for m in DRIVING for part in ("mean", "ci95", "paper")]
    t4 = _csv(run / "tables" / "table4.csv")
    assert [r["agent"] for r in t4] == list(MODELS)
    assert list(t4[0]) == ["agent", *driving_columns, "n"]
    assert {r["n"] for r in t4} == {"1"}
    t5 = _csv(run / "tables" / "table5.csv")
    assert [(r["density"], r["agent"]) for r in t5] == [(d, m) for d in DENSITIES for m in MODELS]
    assert list(t5[0]) == ["density", "agent", *driving_columns, "n"]
    t6 = _csv(run / "tables" / "table6.csv")
    assert [r["agent"] for r in t6] == ["sf-hldm-s", "sf-hldm-e", "sf-hldm"]
    # the paper's values sit beside socialrow's (Table VI, SF-HLDM: 15.440 m/s)
    assert float(t6[2]["avg_speed_mps_paper"]) == pytest.approx(15.44)
    t3 = _csv(run / "tables" / "table3.csv")
    assert [r["model"] for r in t3] == [
        "hmm-bf",
        "hmm-aio",
        "lstm-rnn",
        "bi-lstm",
        "slowfast",
        "sta",
    ]
    for row in t3:
        assert 0.0 <= float(row["f1_mean"]) <= 100.0
    # socialrow's numbers are the evaluation's own: Table V equals summary.json cell by cell
    summary = json.loads((run / "evaluate" / "summary.json").read_text())
    by_key = {(s["density"], s["agent"]): s for s in summary}
    for row in t5:
        s = by_key[(row["density"], row["agent"])]
        assert float(row["avg_speed_mps_mean"]) == pytest.approx(s["avg_speed_mps_mean"])
    for name in ("table3", "table4", "table5", "table6"):
        markdown = (run / "tables" / f"{name}.md").read_text()
        assert markdown.count("\n|") >= 3 and "paper" in markdown


def test_every_figure_has_real_content(run: Path) -> None:
    figures = run / "figures"
    names = {p.stem for p in figures.glob("*.png")}
    assert {"metrics", "distributions", "training_curves"} <= names
    assert {f"birds_eye_{m}" for m in MODELS} <= names
    for png in figures.glob("*.png"):
        assert png.with_suffix(".svg").stat().st_size > 1000, png
        image = matplotlib.image.imread(png)[..., :3]
        pixels = (image.reshape(-1, 3) * 255).astype(int)
        colours = len(np.unique(pixels // 8, axis=0))
        drawn = float((pixels.min(axis=1) < 235).mean())
        assert colours > 30 and drawn > 0.02, (png.name, colours, drawn)


def test_every_video_frame_has_content_and_the_arow_overlay(run: Path) -> None:
    videos = sorted((run / "recorded" / "videos").glob("*.mp4"))
    assert len(videos) == len(MODELS) * len(DENSITIES)
    for video in videos[:: len(DENSITIES)]:  # one per model: decoding all takes long
        frames = read_frames(video)
        trace = load_trace(run / "recorded" / "traces" / f"{video.stem}.npz")
        assert frames.shape[0] == trace.t_s.size  # the reset's frame, then one a step
        assert all(has_content(f) for f in frames), video.name
        # the agent's orange box: idm drives on, and its box shows in every frame but the
        # last (the agent has left the road); a quick-trained model may crawl or crash, its
        # box shrinking under the car, but it shows at some point
        overlaid = np.mean([arow_pixels(f) > 50 for f in frames[:-1]])
        assert overlaid > (0.9 if video.stem.startswith("idm") else 0.0), (video.name, overlaid)


def test_recorded_episodes_are_the_evaluated_ones(run: Path) -> None:
    """Episode 0 of every world drove the same traffic in the evaluation and on film."""

    def rows(path: Path) -> dict[str, Any]:
        lines = path.read_text().splitlines()[1:]
        return {r["key"]: r["rows"] for r in map(json.loads, lines) if r["key"].endswith("|0")}

    evaluated, filmed = (
        rows(run / "evaluate" / "episodes.jsonl"),
        rows(run / "recorded" / "episodes.jsonl"),
    )
    assert filmed.keys() == evaluated.keys() and len(filmed) == 24
    for key, got in filmed.items():
        want = evaluated[key]
        assert [r["avg_speed_mps"] for r in got] == [r["avg_speed_mps"] for r in want], key
    trace = load_trace(next((run / "recorded" / "traces").glob("sf-hldm_medium_ep0.npz")))
    assert trace.meta["agents"] == {"vehicle_0": "sf-hldm"}


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: dict[str, int] = {}
        self.sources: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags[tag] = self.tags.get(tag, 0) + 1
        self.sources += [v or "" for k, v in attrs if k in ("src", "href")]


def test_report_page_holds_everything_and_renders_without_errors(run: Path) -> None:
    page = _Page()
    page.feed((run / "report.html").read_text())
    text = (run / "report.html").read_text()
    assert all(f"Table {n}" in text for n in ("III", "IV", "V", "VI"))
    assert page.tags["table"] >= 4
    assert page.tags["img"] >= 3 + len(MODELS)  # bars, distributions, curves, bird's-eye views
    assert page.tags["video"] == len(MODELS) * len(DENSITIES)
    assert all(s.startswith(("data:", "#", "report_files/")) for s in page.sources)
    results = (run / "results.md").read_text()
    assert f"socialrow reproduce --quick --train --episodes 1 --out {run}" in results
    assert results.count("![") >= 3 + len(MODELS) and "socialrow evaluate" in results
    if CHROMIUM is None:
        pytest.skip("chromium is not installed")
    image, console = _screenshot(run / "report.html", run.parent / "report.png")
    assert console == []
    assert _pixels(image, HEADER_RGB) > 5000  # the tables' header rows


def test_a_second_run_resumes_and_gives_the_same_tables(run: Path) -> None:
    before = {p.name: p.read_bytes() for p in (run / "tables").glob("*")}
    stages = plan_stages(ReproduceConfig(out=run, quick=True, train=True, episodes=1))
    assert all(s.skip_reason for s in stages if s.name.startswith(("train", "intention data")))
    code = main(["reproduce", "--quick", "--train", "--episodes", "1", "--out", str(run)])
    assert code == 0
    assert {p.name: p.read_bytes() for p in (run / "tables").glob("*")} == before


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--episodes", "0"], "--episodes 0"),
        (["--record", "-1"], "--record -1"),
        (["--scenario", "merge", "--train"], "--scenario merge: --train reproduces the paper"),
        (["--scenario", "nowhere"], "--scenario"),
        (["--intention-data", "missing.parquet"], "--intention-data missing.parquet"),
    ],
)
def test_bad_options_are_one_line(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main(["reproduce", *argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not out.exists()
