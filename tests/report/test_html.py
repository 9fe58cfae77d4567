"""The results page: self-contained HTML, and what headless Chromium makes of it."""

from __future__ import annotations

import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from socialrow.intention.evaluate import Scores, SummaryRow
from socialrow.report.html import FILES_DIR, PACKAGES, package_versions, write_report
from socialrow.report.tables import ReportTable, table_iii, table_vi

FIGURE_RGB = (255, 0, 255)
"""The PNG figure's fill: magenta, found nowhere else on the page."""
SVG_RGB = (0, 200, 255)
"""The SVG figure's fill."""
GIF_RGB = (255, 140, 0)
"""The GIF video's frames."""
MP4_RGB = (0, 160, 0)
"""The MP4 video's frames."""
HEADER_RGB = (0x1F, 0x3B, 0x63)
"""The tables' header background (the page's CSS)."""


def _tables() -> list[ReportTable]:
    summary = [
        {"agent": "sf-hldm", "density": "medium", "n": 20}
        | {f"{m}_mean": 1.0 + k for k, m in enumerate(("avg_speed_mps", "min_thw_s"))}
        | {"avg_speed_mps_ci95": 0.25}
    ]
    intention = [SummaryRow("sta", 3, Scores(90.0, 91.0, 92.0, 93.0), Scores(1.0, 1.0, 1.0, 1.0))]
    return [table_vi(summary), table_iii(intention)]


def _figure(path: Path, rgb: tuple[int, int, int]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(3, 2), dpi=60)
    ax.add_patch(plt.Rectangle((0, 0), 1, 1, color=np.array(rgb) / 255))
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.axis("off")
    fig.savefig(path)
    plt.close(fig)
    return path


def _frames(rgb: tuple[int, int, int]) -> list[Any]:
    """Four 96 × 64 frames of one colour, each (64, 96, 3) uint8."""
    return [np.full((64, 96, 3), rgb, dtype=np.uint8) for _ in range(4)]


def _gif(path: Path) -> Path:
    import imageio.v2 as imageio

    imageio.mimsave(path, _frames(GIF_RGB), duration=0.1, loop=0)
    return path


def _mp4(path: Path) -> Path | None:
    """A tiny MP4, or None where imageio has no ffmpeg."""
    import imageio.v2 as imageio

    try:
        imageio.mimsave(path, _frames(MP4_RGB), fps=5, macro_block_size=16)
    except Exception:  # imageio-ffmpeg missing: imageio raises its own error types
        return None
    return path


@pytest.fixture(scope="module")
def media(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    pytest.importorskip("imageio")
    folder = tmp_path_factory.mktemp("media")
    mp4 = _mp4(folder / "episode.mp4")
    return {
        "figures": [
            _figure(folder / "curve.png", FIGURE_RGB),
            _figure(folder / "box.svg", SVG_RGB),
        ],
        "videos": [v for v in (mp4, _gif(folder / "episode.gif")) if v is not None],
        "mp4": mp4 is not None,
    }


def _write(path: Path, media: dict[str, Any], **options: Any) -> Path:
    return write_report(
        path,
        title="socialrow reproduce — test",
        tables=_tables(),
        figures=media["figures"],
        videos=media["videos"],
        commands=["socialrow reproduce --out results", "socialrow intention evaluate data.parquet"],
        versions=package_versions(),
        seeds={"evaluation": 0, "training": [0, 1, 2]},
        notes_markdown="Numbers are **mean ± 95 % CI**.\n\n* one\n* two <script>x</script>\n",
        **options,
    )


class Page(HTMLParser):
    """Tags with their attributes, table rows and text of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data: str) -> None:
        self.text.append(data)

    def all(self, tag: str) -> list[dict[str, str | None]]:
        return [attrs for name, attrs in self.tags if name == tag]


def _parse(path: Path) -> Page:
    page = Page()
    page.feed(path.read_text(encoding="utf-8"))
    page.close()
    return page


def test_report_is_self_contained(tmp_path: Path, media: dict[str, Any]) -> None:
    report = _write(tmp_path / "results" / "report.html", media)
    text = report.read_text(encoding="utf-8")
    assert "http://" not in text and "https://" not in text
    assert "<script" not in text  # the notes' raw HTML is escaped, the page has no JS
    page = _parse(report)
    assert len(page.all("table")) == 2 + 2  # Tables VI and III, versions and seeds
    tables = page.all("table")
    assert [t.get("id") for t in tables[:2]] == ["table6", "table3"]
    assert len(page.all("tr")) == (1 + 3) + (1 + 6) + len(PACKAGES) + 1 + 2
    images = [a["src"] or "" for a in page.all("img")]
    assert [src.split(";")[0] for src in images] == [
        "data:image/png",
        "data:image/svg+xml",
        "data:image/gif",
    ]
    videos = page.all("video")
    sources = [a["src"] or "" for a in page.all("source")]
    if media["mp4"]:
        assert len(videos) == 1 and "controls" in videos[0]
        assert [s.split(";")[0] for s in sources] == ["data:video/mp4"]
    for name, attrs in page.tags:
        for key in ("src", "href"):
            value = attrs.get(key)
            if value is not None:
                assert value.startswith(("data:", "#")), (name, key, value)
    words = " ".join(page.text)
    assert "paper 14.866" in words and "paper 92.5 ± 2.0" in words
    assert "socialrow reproduce --out results" in words
    assert "[0, 1, 2]" in words
    assert "mean ± 95 % CI" in words and "<script>x</script>" in words
    assert not (tmp_path / "results" / FILES_DIR).exists()


def test_large_videos_are_linked_beside_the_report(tmp_path: Path, media: dict[str, Any]) -> None:
    report = _write(tmp_path / "report.html", media, embed_limit_bytes=0)
    page = _parse(report)
    linked = [a["src"] for a in page.all("source")] + [a["src"] for a in page.all("img")][2:]
    assert linked == [f"{FILES_DIR}/{v.name}" for v in media["videos"]]
    for video in media["videos"]:
        assert (tmp_path / FILES_DIR / video.name).read_bytes() == video.read_bytes()
    assert "http" not in report.read_text(encoding="utf-8")


def test_unsupported_files_are_refused(tmp_path: Path, media: dict[str, Any]) -> None:
    bad = tmp_path / "table.csv"
    bad.write_text("a,b\n")
    with pytest.raises(ValueError, match=r"figure .*table\.csv"):
        write_report(
            tmp_path / "r.html",
            title="t",
            tables=[],
            figures=[bad],
            videos=[],
            commands=[],
            versions={},
            seeds={},
        )
    assert not (tmp_path / "r.html").exists()


def test_package_versions() -> None:
    versions = package_versions()
    assert list(versions) == ["python", *PACKAGES]
    assert versions["socialrow"] != "not installed" and versions["numpy"] == np.__version__


# --- headless Chromium -----------------------------------------------------------------------

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CONSOLE = re.compile(r"CONSOLE[:(]|Uncaught")
"""A line of Chromium's stderr that is a message of the page's console (Chromium logs every
console message, whatever its level, as ``INFO:CONSOLE:N] "…", source: …``). Its own noise
(dbus, GPU, sandbox warnings) never matches."""


def _screenshot(page: Path, out: Path) -> tuple[np.ndarray, list[str]]:
    """Render ``page`` headless: the screenshot (H, W, 3) and the page's console lines."""
    assert CHROMIUM is not None
    done = subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--hide-scrollbars",
            "--mute-audio",
            "--disable-extensions",
            "--disable-background-networking",
            "--disable-component-update",
            f"--user-data-dir={out.parent / 'chromium-profile'}",
            "--enable-logging=stderr",
            "--v=0",
            f"--screenshot={out}",
            "--window-size=1200,2000",
            page.resolve().as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=90,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    from PIL import Image

    with Image.open(out) as image:
        pixels = np.asarray(image.convert("RGB")).astype(np.int16)
    return pixels, [line for line in done.stderr.splitlines() if CONSOLE.search(line)]


def _pixels(image: np.ndarray, rgb: tuple[int, int, int], tolerance: int = 3) -> int:
    return int((np.abs(image - np.array(rgb)).max(axis=-1) <= tolerance).sum())


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_chromium_renders_the_page_without_errors(tmp_path: Path, media: dict[str, Any]) -> None:
    report = _write(tmp_path / "report.html", media)
    image, console = _screenshot(report, tmp_path / "report.png")
    assert console == []
    assert image.shape == (2000, 1200, 3)
    white = _pixels(image, (255, 255, 255), 0)
    assert 0.3 * image.shape[0] * image.shape[1] < white < 0.97 * image.shape[0] * image.shape[1]
    assert _pixels(image, HEADER_RGB) > 5000  # both tables' header rows
    assert _pixels(image, (0xA0, 0x34, 0x1C), 40) > 200  # the paper's values' text
    assert _pixels(image, FIGURE_RGB) > 3000  # the PNG figure: 180 × 120 px, mostly fill
    assert _pixels(image, SVG_RGB) > 3000
    assert _pixels(image, GIF_RGB) > 3000  # 96 × 64 px


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_chromium_console_check_sees_page_errors(tmp_path: Path) -> None:
    """The check above is not vacuous: a page that logs an error fails it."""
    bad = tmp_path / "bad.html"
    bad.write_text(
        '<!DOCTYPE html><html><head><meta charset="utf-8"></head><body><p>x</p>'
        "<script>console.error('broken'); null.x;</script></body></html>",
        encoding="utf-8",
    )
    _, console = _screenshot(bad, tmp_path / "bad.png")
    assert any("broken" in line for line in console)
    assert any("Uncaught TypeError" in line for line in console)
