"""Episode videos: the env's frames (A_ROW boxes, violator and victim outlined) with a HUD.

``socialrow evaluate --record N`` films the first N episodes of every world and density
through :class:`EpisodeVideo`, which renders the env after the reset and after every step,
draws a :func:`hud` (time [s]; each agent's speed [m/s], THW [s] and ROW violations so far)
and a colour legend onto the frame, and hands it to a :class:`VideoWriter`.

:class:`VideoWriter` encodes H.264 MP4 with the ffmpeg binary that the ``imageio-ffmpeg``
wheel ships (no system ffmpeg needed); where ``imageio-ffmpeg`` cannot be imported it writes
an animated GIF through imageio's pillow plugin instead (the frames are then held in memory
until :meth:`VideoWriter.close`). Either way the file appears all at once: it is written under
a temporary name beside the target and renamed over it.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from socialrow.envs.rendering import AGENT_BOX_COLOR, VICTIM_COLOR, VIOLATOR_COLOR

Frame = NDArray[np.uint8]
"""An (H, W, 3) uint8 RGB image."""

MP4_SUFFIX = ".mp4"
GIF_SUFFIX = ".gif"
MP4_QUALITY = 5
"""imageio-ffmpeg's quality (0–10, 10 best): ~100–300 kB for a 40 s highway episode."""

HUD_FONT_PX = 12
"""Height of the HUD's text [px]."""
HUD_LINE_PX = 14
"""Distance between HUD lines [px]."""
HUD_PAD_PX = 4
"""Margin inside the HUD box and between the box and the frame's edge [px]."""
HUD_BACKGROUND = (0, 0, 0, 150)
"""Translucent black behind the HUD text (RGBA)."""
HUD_TEXT = (255, 255, 255)

LEGEND: tuple[tuple[tuple[int, int, int], str], ...] = (
    (AGENT_BOX_COLOR[:3], "agent A_ROW"),
    (VIOLATOR_COLOR, "violator"),
    (VICTIM_COLOR, "victim"),
)
"""Swatches of the legend: colour and what it marks."""


def ffmpeg_available() -> bool:
    """Whether ``imageio-ffmpeg`` (and so MP4 writing) can be imported."""
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


def even_frame(frame: Frame) -> Frame:
    """``frame`` grown to even width and height (H.264's 4:2:0 chroma needs both), by
    repeating its last row / column; unchanged when both are even already."""
    h, w = frame.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return frame
    return np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


class VideoWriter:
    """Writes frames to an MP4 (or, without ``imageio-ffmpeg``, a GIF) file.

    Usage::

        with VideoWriter(path, fps_hz=10.0) as video:
            for frame in frames:
                video.append(frame)
        written = video.path  # .mp4, or .gif when ffmpeg is missing

    The file is written under a temporary name beside ``path`` and renamed to it by
    :meth:`close`; an exception inside the ``with`` block removes the temporary file and
    leaves ``path`` as it was.

    Args:
        path: the video's file; its suffix is replaced by ``.mp4`` or ``.gif``.
        fps_hz: frames per second [Hz] (an env's ``1 / dt_s`` plays in real time).
        gif: write a GIF even when ``imageio-ffmpeg`` is available.
    """

    def __init__(self, path: Path | str, fps_hz: float, *, gif: bool = False) -> None:
        if not (math.isfinite(fps_hz) and fps_hz > 0):
            raise ValueError(f"fps_hz must be a positive number, got {fps_hz}")
        self.fps_hz = float(fps_hz)
        self.gif = gif or not ffmpeg_available()
        self.path = Path(path).with_suffix(GIF_SUFFIX if self.gif else MP4_SUFFIX)
        self.frames = 0
        self._size: tuple[int, int] | None = None
        self._held: list[Frame] = []
        self._encoder: Any = None
        self._tmp: Path | None = None

    def append(self, frame: Frame) -> None:
        """Add one (H, W, 3) uint8 RGB frame; every frame must have the first one's size."""
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"a frame is (H, W, 3) uint8, got {frame.shape} {frame.dtype}")
        size = (int(frame.shape[1]), int(frame.shape[0]))
        if self._size is None:
            self._open(size)
        elif size != self._size:
            raise ValueError(f"frame is {size[0]}x{size[1]} px, the video {self._size} px")
        if self.gif:
            self._held.append(frame.copy())
        else:
            self._encoder.send(np.ascontiguousarray(even_frame(frame)))
        self.frames += 1

    def _open(self, size: tuple[int, int]) -> None:
        self._size = size
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            dir=self.path.parent, prefix=f".{self.path.stem}.", suffix=self.path.suffix
        )
        os.close(fd)
        self._tmp = Path(tmp)
        if self.gif:
            return
        import imageio_ffmpeg

        width, height = size
        self._encoder = imageio_ffmpeg.write_frames(
            str(self._tmp),
            (width + width % 2, height + height % 2),
            fps=self.fps_hz,
            codec="libx264",
            quality=MP4_QUALITY,
            macro_block_size=1,  # even_frame pads; no rescaling to multiples of 16
            ffmpeg_log_level="error",
            output_params=["-movflags", "+faststart"],
        )
        self._encoder.send(None)  # start ffmpeg

    def close(self) -> Path:
        """Finish the file and move it into place; returns the path written.

        Raises:
            ValueError: no frame was appended.
        """
        if self._tmp is None:
            raise ValueError(f"{self.path}: no frames to write")
        try:
            if self.gif:
                import imageio.v3 as iio

                iio.imwrite(
                    self._tmp,
                    np.stack(self._held),
                    plugin="pillow",
                    extension=GIF_SUFFIX,
                    duration=1000.0 / self.fps_hz,  # [ms] per frame
                    loop=0,
                )
                self._held = []
            else:
                self._encoder.close()
                self._encoder = None
            os.replace(self._tmp, self.path)
        except BaseException:
            self.abort()
            raise
        self._tmp = None
        return self.path

    def abort(self) -> None:
        """Stop writing and remove the temporary file (``path`` is left as it was)."""
        if self._encoder is not None:
            with contextlib.suppress(Exception):  # ffmpeg's own failure: the file goes anyway
                self._encoder.close()
            self._encoder = None
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
            self._tmp = None
        self._held = []

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            if self._tmp is not None:
                self.close()
        else:
            self.abort()


def _font(size_px: int) -> Any:
    """Pillow's built-in font at ``size_px`` (its bitmap font where FreeType is missing)."""
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size_px)
    except (TypeError, OSError, ImportError):
        return ImageFont.load_default()


def hud(frame: Frame, lines: Sequence[str], *, legend: bool = True) -> Frame:
    """``frame`` with ``lines`` of text in a translucent box at its top-left corner and, when
    ``legend``, the colour legend (:data:`LEGEND`) at its bottom-right corner.

    Lines that do not fit the frame's height are cut, the last one shown saying how many.

    Args:
        frame: (H, W, 3) uint8 RGB image (not modified).
        lines: the HUD's text, one entry per line.
        legend: draw the legend.

    Returns:
        A new (H, W, 3) uint8 RGB image.
    """
    from PIL import Image, ImageDraw

    image = Image.fromarray(np.ascontiguousarray(frame, dtype=np.uint8), "RGB")
    layer = Image.new("RGBA", image.size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(layer)
    font = _font(HUD_FONT_PX)
    pad, step = HUD_PAD_PX, HUD_LINE_PX
    legend_px = step + 4 + pad if legend else 0  # the legend's box and a gap above it
    room = max(1, (image.height - 4 * pad - legend_px) // step)
    lines = list(lines)
    if len(lines) > room:
        lines = [*lines[: room - 1], f"+{len(lines) - room + 1} more"]
    if lines:
        width = max(draw.textlength(line, font=font) for line in lines)
        draw.rectangle(
            (pad, pad, pad + 2 * pad + width, pad + 2 * pad + step * len(lines)),
            fill=HUD_BACKGROUND,
        )
        for k, line in enumerate(lines):
            draw.text((2 * pad, 2 * pad + k * step), line, font=font, fill=HUD_TEXT)
    if legend:
        swatch = step - 4
        widths = [swatch + pad + draw.textlength(text, font=font) for _, text in LEGEND]
        total = sum(widths) + 2 * pad * len(LEGEND)
        x = image.width - pad - total
        y = image.height - pad - step - 2
        draw.rectangle((x - pad, y - 2, image.width - pad, y + step + 2), fill=HUD_BACKGROUND)
        for (color, text), w in zip(LEGEND, widths, strict=True):
            draw.rectangle((x, y + 2, x + swatch, y + 2 + swatch), fill=(*color, 255))
            draw.text((x + swatch + pad, y), text, font=font, fill=HUD_TEXT)
            x += w + 2 * pad
    image.paste(layer, (0, 0), layer)
    return np.asarray(image, dtype=np.uint8).copy()


def hud_lines(
    time_s: float, infos: Mapping[str, Mapping[str, Any]], labels: Mapping[str, str] | None = None
) -> list[str]:
    """The HUD's text: the time, then one line per agent in ``infos``.

    Args:
        time_s: time since the reset [s].
        infos: the env's ``infos`` (``speed_mps`` [m/s], ``thw_s`` [s], ``row_violations``:
            committed so far).
        labels: agent name → its type (``vehicle_0`` → ``idm``), shown after the name.
    """
    lines = [f"t {time_s:5.1f} s"]
    for agent, info in infos.items():
        thw = float(info.get("thw_s", math.inf))
        label = f" {labels[agent]}" if labels and agent in labels else ""
        lines.append(
            f"{agent}{label}: {float(info.get('speed_mps', math.nan)):4.1f} m/s, "
            f"THW {f'{thw:.1f} s' if math.isfinite(thw) else 'inf'}, "
            f"ROW {int(info.get('row_violations', 0))}"
        )
    return lines


class EpisodeVideo:
    """Films one episode: :meth:`observe` after the reset and after every step, then
    :meth:`close`.

    Each frame is ``env.render()`` (the env must be made with ``render_mode="rgb_array"``)
    with the :func:`hud` of that moment's ``infos``. The video plays at ``1 / dt_s``, i.e.
    in real time.

    Args:
        env: the env, right after its reset.
        path: the video's file (suffix set by :class:`VideoWriter`).
        labels: agent name → its type, shown in the HUD.
        gif: write a GIF even when MP4 can be written.
    """

    def __init__(
        self,
        env: Any,
        path: Path | str,
        labels: Mapping[str, str] | None = None,
        *,
        gif: bool = False,
    ) -> None:
        if getattr(env, "render_mode", None) != "rgb_array":
            raise ValueError("EpisodeVideo needs an env made with render_mode='rgb_array'")
        self.labels = dict(labels or {})
        self.writer = VideoWriter(path, 1.0 / float(env.config.dt_s), gif=gif)

    def observe(self, env: Any, infos: Mapping[str, Mapping[str, Any]]) -> None:
        """Add the frame of the env's last reset or step."""
        frame = env.render()
        if frame is None:
            raise ValueError("env.render() gave no frame")
        self.writer.append(hud(frame, hud_lines(float(env.time_s), infos, self.labels)))

    def close(self) -> Path:
        """Finish the video; returns the path written (``.mp4`` or ``.gif``)."""
        return self.writer.close()

    def abort(self) -> None:
        """Throw the unfinished video away."""
        self.writer.abort()
