"""The results page ``report.html``: one self-contained file, no network, no JavaScript.

:func:`write_report` writes the tables (:class:`~socialrow.report.tables.ReportTable`), the
figures, the videos, the exact commands, the package versions and the seeds into one HTML file
with inline CSS. Figures (PNG, SVG, JPEG, GIF) are embedded as base64 ``data:`` URIs in
``<img>`` — SVG too, rather than inline ``<svg>``, so that matplotlib's element ids of two
figures cannot collide and no script in an SVG runs. Videos are embedded the same way (MP4 in
``<video controls>``, GIF in ``<img>``) while their total stays within
:data:`EMBED_LIMIT_BYTES`; the rest are copied beside the page into ``report_files/`` and
linked relatively, so the page still opens from a folder without a server. No image, video or
style sheet comes from the network (the notes' Markdown images are dropped; its links stay
links).
"""

from __future__ import annotations

import base64
import html
import json
import platform
import shutil
import urllib.parse
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from socialrow.journal import atomic_write_text
from socialrow.report.tables import ReportTable

EMBED_LIMIT_BYTES = 8 * 1024 * 1024
"""Most bytes of videos embedded in the page [B]; later videos are linked from ``report_files/``."""

FILES_DIR = "report_files"
"""Folder beside the report that holds the videos too large to embed."""

FIGURE_TYPES: dict[str, str] = {
    ".png": "image/png",
    ".svg": "image/svg+xml",
    ".jpg": "image/jpeg",
    ".jpeg": "image/jpeg",
    ".gif": "image/gif",
}
"""Figure file types and their MIME types."""

VIDEO_TYPES: dict[str, str] = {".mp4": "video/mp4", ".gif": "image/gif", ".webm": "video/webm"}
"""Video file types and their MIME types (a GIF shows in ``<img>``, the others in ``<video>``)."""

PACKAGES: tuple[str, ...] = (
    "socialrow",
    "numpy",
    "torch",
    "torchrl",
    "highway-env",
    "pettingzoo",
    "gymnasium",
)
"""Distributions whose versions :func:`package_versions` reports (with Python's)."""

CSS = """
:root { color-scheme: light; }
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 2rem auto;
  max-width: 1400px; padding: 0 1.5rem; color: #1a1a1a; background: #ffffff; line-height: 1.45; }
h1 { font-size: 1.7rem; margin-bottom: 0.3rem; }
h2 { font-size: 1.3rem; border-bottom: 2px solid #d0d7de; padding-bottom: 0.2rem;
  margin-top: 2.2rem; }
nav a { margin-right: 1rem; color: #0b4f9c; }
table { border-collapse: collapse; margin: 1rem 0; font-size: 0.88rem; }
caption { text-align: left; font-size: 1rem; padding-bottom: 0.4rem; }
th, td { border: 1px solid #c8cdd2; padding: 0.3rem 0.55rem; vertical-align: top; }
thead th { background: #1f3b63; color: #ffffff; font-weight: 600; }
tbody th { text-align: left; font-weight: 600; background: #f3f5f8; white-space: nowrap; }
tbody tr:nth-child(even) td { background: #fafbfc; }
td { text-align: right; white-space: nowrap; }
td .ours { display: block; color: #111111; font-weight: 600; }
td .paper { display: block; color: #a0341c; font-size: 0.8rem; }
td.missing .ours { color: #8a8a8a; font-weight: 400; }
.table-note { color: #555555; font-size: 0.85rem; max-width: 70rem; }
.table-wrap { overflow-x: auto; }
figure { margin: 1rem 0 1.6rem 0; }
figure img, figure video { max-width: 100%; height: auto; border: 1px solid #d0d7de; }
figcaption { color: #444444; font-size: 0.85rem; margin-top: 0.3rem; }
pre { background: #f6f8fa; border: 1px solid #d0d7de; padding: 0.6rem 0.8rem;
  overflow-x: auto; font-size: 0.85rem; }
table.kv td { text-align: left; }
.notes { max-width: 70rem; }
"""
"""The page's style sheet (inline in ``<style>``)."""


def package_versions() -> dict[str, str]:
    """Versions of Python and :data:`PACKAGES` (``"not installed"`` where one is missing)."""
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def _data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def _figure(path: Path) -> str:
    mime = FIGURE_TYPES.get(path.suffix.lower())
    if mime is None:
        raise ValueError(f"figure {path}: use one of {', '.join(FIGURE_TYPES)}")
    name = html.escape(path.name)
    return (
        f'<figure><img src="{_data_uri(path, mime)}" alt="{name}">'
        f"<figcaption>{name}</figcaption></figure>"
    )


def _videos(paths: Sequence[Path], report: Path, embed_limit_bytes: int) -> list[str]:
    """``<figure>``\\ s of the videos: embedded within the budget, else copied and linked."""
    out = []
    embedded = 0
    used: set[str] = set()
    for path in paths:
        suffix = path.suffix.lower()
        mime = VIDEO_TYPES.get(suffix)
        if mime is None:
            raise ValueError(f"video {path}: use one of {', '.join(VIDEO_TYPES)}")
        size = path.stat().st_size
        if embedded + size <= embed_limit_bytes:
            embedded += size
            src = _data_uri(path, mime)
        else:
            name = path.name
            k = 1
            while name in used:
                name = f"{path.stem}-{k}{path.suffix}"
                k += 1
            used.add(name)
            target = report.parent / FILES_DIR / name
            target.parent.mkdir(parents=True, exist_ok=True)
            if path.resolve() != target.resolve():
                shutil.copyfile(path, target)
            src = f"{FILES_DIR}/{urllib.parse.quote(name)}"
        label = html.escape(path.name)
        if suffix == ".gif":
            media = f'<img src="{src}" alt="{label}">'
        else:
            media = (
                f'<video controls muted loop playsinline preload="metadata">'
                f'<source src="{src}" type="{mime}">{label}</video>'
            )
        out.append(f"<figure>{media}<figcaption>{label}</figcaption></figure>")
    return out


def _key_values(values: Mapping[str, Any]) -> str:
    rows = []
    for key, value in values.items():
        text = value if isinstance(value, str) else json.dumps(value, default=str)
        rows.append(
            f'<tr><th scope="row">{html.escape(str(key))}</th>'
            f"<td><code>{html.escape(text)}</code></td></tr>"
        )
    return f'<table class="kv"><tbody>{"".join(rows)}</tbody></table>'


def _markdown(text: str) -> str:
    """Notes in Markdown → HTML (CommonMark and tables; raw HTML escaped, images dropped so
    that nothing is fetched)."""
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark", {"html": False}).enable("table").disable("image")
    return md.render(text)


def render_report(
    *,
    title: str,
    tables: Sequence[ReportTable],
    figures: Sequence[Path],
    video_html: Sequence[str],
    commands: Sequence[str],
    versions: Mapping[str, str],
    seeds: Mapping[str, Any],
    notes_markdown: str = "",
) -> str:
    """The page's HTML text (:func:`write_report` without the files; ``video_html`` are the
    videos' ``<figure>`` elements)."""
    sections: list[tuple[str, str, str]] = []
    if notes_markdown.strip():
        sections.append(("notes", "Notes", f'<div class="notes">{_markdown(notes_markdown)}</div>'))
    if tables:
        body = "".join(f'<div class="table-wrap">{t.to_html()}</div>' for t in tables)
        sections.append(("tables", "Tables", body))
    if figures:
        sections.append(("figures", "Figures", "".join(_figure(Path(p)) for p in figures)))
    if video_html:
        sections.append(("videos", "Videos", "".join(video_html)))
    commands_html = "".join(f"<pre><code>{html.escape(c)}</code></pre>" for c in commands)
    sections.append(("commands", "Commands", commands_html or "<p>–</p>"))
    sections.append(("versions", "Versions", _key_values(versions)))
    sections.append(("seeds", "Seeds", _key_values(seeds)))
    nav = "".join(f'<a href="#{key}">{html.escape(name)}</a>' for key, name, _ in sections)
    body = "\n".join(
        f'<section id="{key}"><h2>{html.escape(name)}</h2>\n{content}</section>'
        for key, name, content in sections
    )
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{html.escape(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
        f"<h1>{html.escape(title)}</h1>\n<nav>{nav}</nav>\n{body}\n</body>\n</html>\n"
    )


def write_report(
    path: str | Path,
    *,
    title: str,
    tables: Sequence[ReportTable],
    figures: Sequence[Path],
    videos: Sequence[Path],
    commands: Sequence[str],
    versions: Mapping[str, str],
    seeds: Mapping[str, Any],
    notes_markdown: str = "",
    embed_limit_bytes: int = EMBED_LIMIT_BYTES,
) -> Path:
    """Write the self-contained results page atomically.

    Args:
        path: the page, e.g. ``results/report.html`` (its folder is created).
        title: the page's title and heading.
        tables: the paper tables, in order.
        figures: PNG / SVG (also JPEG, GIF) files, embedded in order.
        videos: MP4 / GIF (also WebM) files: embedded while their total size stays within
            ``embed_limit_bytes``, the others copied to ``report_files/`` beside the page.
        commands: the exact commands that produced the results, one per block.
        versions: package → version (:func:`package_versions`).
        seeds: what each seed seeded → the seed(s) (JSON-encoded unless a string).
        notes_markdown: a Markdown section at the top of the page (raw HTML is escaped,
            images are dropped).
        embed_limit_bytes: most bytes of videos embedded in the page [B].

    Returns:
        The page's path.

    Raises:
        ValueError: a figure or video of an unsupported type.
    """
    report = Path(path)
    report.parent.mkdir(parents=True, exist_ok=True)
    for figure in figures:
        if Path(figure).suffix.lower() not in FIGURE_TYPES:
            raise ValueError(f"figure {figure}: use one of {', '.join(FIGURE_TYPES)}")
    for video in videos:
        if Path(video).suffix.lower() not in VIDEO_TYPES:
            raise ValueError(f"video {video}: use one of {', '.join(VIDEO_TYPES)}")
    text = render_report(
        title=title,
        tables=tables,
        figures=[Path(f) for f in figures],
        video_html=_videos([Path(v) for v in videos], report, embed_limit_bytes),
        commands=commands,
        versions=versions,
        seeds=seeds,
        notes_markdown=notes_markdown,
    )
    atomic_write_text(report, text)
    return report


__all__ = [
    "EMBED_LIMIT_BYTES",
    "FIGURE_TYPES",
    "FILES_DIR",
    "PACKAGES",
    "VIDEO_TYPES",
    "package_versions",
    "render_report",
    "write_report",
]
