"""Episode videos (``socialrow evaluate --record N``): real frames with the A_ROW overlay and the
HUD, MP4 through imageio-ffmpeg or GIF without it, written atomically, no metric changed."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import imageio.v3 as iio
import numpy as np
import pytest

from socialrow.cli import main
from socialrow.envs import parallel_env
from socialrow.envs.rendering import AGENT_BOX_COLOR, VICTIM_COLOR, VIOLATOR_COLOR
from socialrow.evaluate import (
    EPISODES_FILE,
    AgentSpec,
    EvaluationError,
    EvaluationPlan,
    evaluate,
    media_stem,
    run_job,
    run_on_ray,
)
from socialrow.report.trace import load_trace
from socialrow.report.video import (
    GIF_SUFFIX,
    HUD_PAD_PX,
    MP4_SUFFIX,
    VideoWriter,
    hud,
    hud_lines,
)

DURATION_S = 3.0
STEPS = 30  # DURATION_S / dt_s (0.1 s)
ROAD_GREY = np.array([100, 100, 100])
"""highway-env's background and asphalt."""
_ALPHA = AGENT_BOX_COLOR[3] / 255.0
AGENT_BOX_ON_ROAD = np.round(np.array(AGENT_BOX_COLOR[:3]) * _ALPHA + ROAD_GREY * (1 - _ALPHA))
"""An agent's translucent A_ROW box as it shows on the road: (191, 124, 41)."""
HUD_REGION = (slice(0, 60), slice(0, 260))
"""Top-left rows and columns that the HUD box covers on a one-agent highway frame [px]."""


def short_plan(*agents: str, episodes: int = 2) -> EvaluationPlan:
    return EvaluationPlan(
        agents=tuple(AgentSpec.parse(a) for a in agents),
        densities=(60.0,),
        episodes=episodes,
        seed=3,
        env_options={"duration_s": DURATION_S},
    )


def read_frames(path: Path) -> np.ndarray:
    """(T, H, W, 3) frames of a video file."""
    plugin = "pillow" if path.suffix == GIF_SUFFIX else "FFMPEG"
    frames = iio.imread(path, plugin=plugin, index=None)
    return np.asarray(frames)[..., :3]


def has_content(frame: np.ndarray) -> bool:
    """A drawn road, not a blank or black frame: many colours, contrast, the road's grey."""
    pixels = frame.reshape(-1, 3).astype(int)
    colours = len(np.unique(pixels // 8, axis=0))
    grey = (np.abs(pixels - ROAD_GREY).max(axis=1) < 8).mean()
    return colours > 20 and float(pixels.std()) > 10.0 and grey > 0.3


def arow_pixels(frame: np.ndarray) -> int:
    """Pixels of an agent's A_ROW box (orange over the road, within the codec's error), the
    HUD and the legend left out."""
    region = frame[60:180, 260:640].astype(int)
    return int((np.abs(region - AGENT_BOX_ON_ROAD).max(axis=-1) < 30).sum())


def white_pixels(frame: np.ndarray) -> int:
    """Near-white pixels in the HUD's corner (its text)."""
    return int((frame[HUD_REGION].min(axis=-1) > 220).sum())


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict[str, Any]]]:
    """Two IDM episodes on two workers (a forked one among them), the first one filmed."""
    out = tmp_path_factory.mktemp("recorded")
    rows = evaluate(short_plan("idm"), out_dir=out, workers=2, record=1)
    return out, rows


def test_every_frame_has_content_the_arow_overlay_and_the_hud(
    recorded: tuple[Path, list[dict[str, Any]]],
) -> None:
    out, _ = recorded
    assert sorted(p.name for p in (out / "videos").iterdir()) == ["shared_low_ep0.mp4"]
    frames = read_frames(out / "videos" / "shared_low_ep0.mp4")
    assert frames.shape == (STEPS + 1, 200, 900, 3)  # the reset, then every step
    for k, frame in enumerate(frames):
        assert has_content(frame), f"frame {k} is blank"
        assert white_pixels(frame) > 50, f"frame {k} has no HUD"
    # the agent's box shows while it drives; the last frame is the road after it left
    counts = [arow_pixels(frame) for frame in frames[:-1]]
    assert min(counts) > 100, counts
    raw = parallel_env(density=60.0, render_mode="rgb_array", duration_s=DURATION_S)
    raw.reset(seed=0)
    plain = raw.render()
    raw.close()
    assert plain is not None
    assert white_pixels(plain) == 0  # the HUD's text is not the road's


def test_the_trace_is_saved_beside_the_video(recorded: tuple[Path, list[dict[str, Any]]]) -> None:
    out, _ = recorded
    assert sorted(p.name for p in (out / "traces").iterdir()) == ["shared_low_ep0.npz"]
    trace = load_trace(out / "traces" / "shared_low_ep0.npz")
    assert trace.t_s.shape == (STEPS + 1,)
    assert trace.meta["episode"] == 0 and trace.meta["agents"] == {"vehicle_0": "idm"}
    assert not list((out / "videos").glob(".*")) and not list((out / "traces").glob(".*"))


def test_recording_changes_no_metric(recorded: tuple[Path, list[dict[str, Any]]]) -> None:
    out, rows = recorded
    assert evaluate(short_plan("idm")) == rows  # not recorded, in this process
    job = short_plan("aggressive", "idm", episodes=1).jobs()[0]
    filmed = run_job(job, record=True)
    plain = run_job(job)
    assert filmed["rows"] == plain["rows"]
    assert filmed["video"]["suffix"] == MP4_SUFFIX and filmed["video"]["data"]
    assert filmed["trace"][:2] == b"PK"  # an .npz is a zip
    assert "video" not in plain and "trace" not in plain
    header = json.loads((out / EPISODES_FILE).read_text().splitlines()[0])
    assert "record" not in json.dumps(header)


@pytest.mark.parametrize("engine", ["highway-env", "vectorized"])
def test_violator_and_victim_are_outlined(engine: str, tmp_path: Path) -> None:
    plan = EvaluationPlan(
        agents=(AgentSpec("aggressive"),),
        densities=(150.0,),
        episodes=3,
        seed=1,
        env_options={"duration_s": 15.0, "engine": engine},
    )
    job = plan.jobs()[2]  # its agent cuts in once
    filmed = run_job(job, record=True)
    assert filmed["rows"] == run_job(job)["rows"]
    assert filmed["rows"][0]["row_violations"] == 1
    path = tmp_path / f"v{filmed['video']['suffix']}"
    path.write_bytes(filmed["video"]["data"])
    frames = read_frames(path)[:, :150].astype(int)  # above the legend
    red = (np.abs(frames - VIOLATOR_COLOR).max(axis=-1) < 50).sum(axis=(1, 2))
    blue = (np.abs(frames - VICTIM_COLOR).max(axis=-1) < 50).sum(axis=(1, 2))
    assert ((red > 20) & (blue > 20)).any()  # the pair, drawn at the event's steps
    assert (red > 20).sum() < len(frames) // 4  # only there


def test_hud_is_drawn_over_the_corner_only() -> None:
    frame = np.full((200, 900, 3), 100, dtype=np.uint8)
    infos = {"vehicle_0": {"speed_mps": 24.5, "thw_s": np.inf, "row_violations": 2}}
    lines = hud_lines(1.5, infos, {"vehicle_0": "idm"})
    assert lines == ["t   1.5 s", "vehicle_0 idm: 24.5 m/s, THW inf, ROW 2"]
    drawn = hud(frame, lines, legend=False)
    assert drawn.shape == frame.shape and drawn.dtype == np.uint8
    assert (frame == 100).all()  # not modified
    assert white_pixels(drawn) > 50
    assert (drawn[60:] == frame[60:]).all() and (drawn[:, 260:] == frame[:, 260:]).all()
    legend = hud(frame, [], legend=True)
    assert (legend[:150] == frame[:150]).all() and (legend[180:] != frame[180:]).any()
    many = hud(frame, [f"line {k}" for k in range(40)], legend=False)
    assert (many[-HUD_PAD_PX:] == frame[-HUD_PAD_PX:]).all()  # cut to what fits the frame
    both = hud(frame, [f"line {k}" for k in range(40)], legend=True)
    box = both[:, :100] != frame[:, :100]  # the HUD box's columns: the legend is further right
    assert box[:150].any() and not box[-HUD_PAD_PX - 20 :].any()  # above the legend's row


def _frames(n: int, size: tuple[int, int]) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, size=(*size, 3), dtype=np.uint8)
    return [np.roll(base, 3 * k, axis=1) for k in range(n)]


def test_mp4_of_odd_size_frames_is_padded_to_even(tmp_path: Path) -> None:
    with VideoWriter(tmp_path / "v.anything", fps_hz=10.0) as video:
        for frame in _frames(7, (31, 41)):
            video.append(frame)
    assert video.path == tmp_path / "v.mp4" and video.frames == 7
    frames = read_frames(video.path)
    assert frames.shape == (7, 32, 42, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.mp4"]


def test_without_imageio_ffmpeg_a_gif_is_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import raises ImportError
    frames = _frames(5, (31, 41))
    with VideoWriter(tmp_path / "v.mp4", fps_hz=10.0) as video:
        for frame in frames:
            video.append(frame)
    assert video.path == tmp_path / "v.gif"
    back = read_frames(video.path)
    assert back.shape == (5, 31, 41, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.gif"]


def test_a_failed_video_leaves_nothing(tmp_path: Path) -> None:
    (tmp_path / "v.mp4").write_bytes(b"old")
    with pytest.raises(ValueError, match="frame is"):
        with VideoWriter(tmp_path / "v.mp4", fps_hz=10.0) as video:
            video.append(_frames(1, (30, 40))[0])
            video.append(_frames(1, (32, 40))[0])  # another size
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.mp4"]
    assert (tmp_path / "v.mp4").read_bytes() == b"old"


def test_gif_fallback_through_evaluate(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    evaluate(short_plan("idm", episodes=1), out_dir=tmp_path, record=1)
    frames = read_frames(tmp_path / "videos" / "shared_low_ep0.gif")
    assert frames.shape[0] == STEPS + 1
    assert all(has_content(frame) for frame in frames)
    assert min(arow_pixels(frame) for frame in frames[:-1]) > 100


def test_media_stems_are_file_names() -> None:
    plan = EvaluationPlan(
        agents=(AgentSpec("socialrow.agents.rule_based:IDMAgent"),),
        densities=("0:60/20:150",),
        episodes=1,
        each=True,
        env_options={"duration_s": DURATION_S},
    )
    assert media_stem(plan.jobs()[0]) == "socialrow.agents.rule_based-IDMAgent_0-60-20-150_ep0"


def test_cli_records_and_a_resume_films_only_what_has_no_video(tmp_path: Path) -> None:
    out = tmp_path / "out"
    argv = ["evaluate", "--agent", "idm", "--density", "low", "--duration", str(DURATION_S)]
    assert main([*argv, "--episodes", "1", "--record", "1", "--out", str(out)]) == 0
    first = out / "videos" / "shared_low_ep0.mp4"
    before = first.stat().st_mtime_ns, first.read_bytes()
    sentinel = out / "videos" / "shared_low_ep1.mp4"  # a video whose episode is not journalled
    sentinel.write_bytes(b"kept")
    # more episodes and --record: not refused (recording is not in the journal header)
    assert main([*argv, "--episodes", "3", "--record", "3", "--out", str(out)]) == 0
    assert (first.stat().st_mtime_ns, first.read_bytes()) == before
    assert sentinel.read_bytes() == b"kept"
    assert read_frames(out / "videos" / "shared_low_ep2.mp4").shape[0] == STEPS + 1
    assert sorted(p.name for p in (out / "traces").iterdir()) == [
        "shared_low_ep0.npz",
        "shared_low_ep2.npz",
    ]
    assert len((out / EPISODES_FILE).read_text().splitlines()) == 1 + 3


@pytest.mark.parametrize(
    ("extra", "reason"),
    [
        (["--record", "-1", "--out", "@out"], "must be at least 0"),
        (["--record", "x", "--out", "@out"], "--record x"),
        (["--record", "2.5", "--out", "@out"], "--record 2.5"),
        (["--record", "1"], "needs --out"),
    ],
)
def test_cli_bad_record_is_one_line(
    extra: list[str], reason: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    extra = [str(tmp_path / "out") if a == "@out" else a for a in extra]
    rc = main(["evaluate", "--episodes", "1", "--duration", "3", *extra])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith("error: --record"), err
    assert reason in lines[0], err
    assert not (tmp_path / "out").exists()


def test_evaluate_refuses_bad_record() -> None:
    with pytest.raises(EvaluationError, match="--record must be at least 0"):
        evaluate(short_plan("idm"), record=-1)
    with pytest.raises(EvaluationError, match="needs --out"):
        evaluate(short_plan("idm"), record=1)


class _Ref:
    """A Ray object reference: hashable, holding its task's result."""

    def __init__(self, result: Any) -> None:
        self.result = result


class _InlineRay:
    """Just enough of ``ray`` for :func:`run_on_ray`: tasks run here, when submitted."""

    exceptions = SimpleNamespace(
        WorkerCrashedError=RuntimeError, NodeDiedError=RuntimeError, OutOfMemoryError=MemoryError
    )

    def __init__(self) -> None:
        self.calls: list[tuple[Any, ...]] = []

    def is_initialized(self) -> bool:
        return True

    def remote(self, **_: Any) -> Any:
        def wrap(fn: Any) -> Any:
            def submit(*args: Any) -> _Ref:
                self.calls.append(args)
                return _Ref(fn(*args))

            return SimpleNamespace(remote=submit)

        return wrap

    def wait(self, refs: list[Any], num_returns: int = 1, timeout: Any = None) -> Any:
        return refs[:num_returns], refs[num_returns:]

    def get(self, ref: _Ref) -> Any:
        return ref.result

    def cancel(self, ref: Any) -> None:
        pass


def test_ray_tasks_bring_their_video_back() -> None:
    jobs = short_plan("idm").jobs()
    results: list[dict[str, Any]] = []
    fake = _InlineRay()
    run_on_ray(fake, jobs, results.append, filmed={jobs[1].key})
    assert [args[1] for args in fake.calls] == [False, True]
    by_key = {r["key"]: r for r in results}
    assert "video" not in by_key[jobs[0].key]
    assert by_key[jobs[1].key]["video"]["suffix"] == MP4_SUFFIX
