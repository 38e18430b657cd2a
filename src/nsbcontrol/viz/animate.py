"""Animations of a run: robots with heading, safety rings, trails and the time; GIF (Pillow) or MP4."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.patches import Circle as CirclePatch
from numpy.typing import NDArray

from ..errors import NSBError
from ..run.folder import RunData
from .figures import arena, data_bounds, new_figure, robot_colors

#: Resolution of the animation frames (dots per inch of the 6 × 6 in figure).
DPI_VIDEO = 80


def ffmpeg_path() -> str | None:
    """The ffmpeg binary shipped by imageio-ffmpeg (the ``video`` extra), if installed."""
    try:
        import imageio_ffmpeg  # type: ignore[import-untyped,import-not-found,unused-ignore]
    except ImportError:
        return None
    try:
        return str(imageio_ffmpeg.get_ffmpeg_exe())
    except RuntimeError:
        return None


#: Frames an animation has at most (a GIF of 10 000 frames is already hundreds of MB).
MAX_FRAMES = 10_000


def check_frames(duration: float, fps: int, speed: float) -> int:
    """The frames of an animation of ``duration`` simulated seconds, or an NSBError when there
    would be more than :data:`MAX_FRAMES`."""
    if fps < 1 or not 0 < speed < math.inf:
        raise NSBError(f"animation: expected fps >= 1 and a finite speed > 0, got fps={fps}, speed={speed}")
    frames = int(duration * fps / speed) + 1
    if frames > MAX_FRAMES:
        raise NSBError(f"animation: --fps {fps} at --speed {speed:g} makes {frames} frames of "
                       f"{duration:g} s; at most {MAX_FRAMES} (raise --speed or lower --fps)")
    return frames


def animate(run: RunData, path: Path | None = None, fps: int = 10, speed: float = 4.0,
            length: float | None = None, trail: float = 5.0) -> Path:
    """Write an animation of the run; returns its path.

    Args:
        path: output file, ``.gif`` (default ``animation.gif``: Pillow, no external tools) or
            ``.mp4`` (needs ffmpeg: ``pip install 'nsbcontrol[video]'``).
        fps: frames per second of the video.
        speed: simulated seconds per second of video.
        length: simulated seconds to show from the start (default: all).
        trail: seconds of path drawn behind each robot.
    """
    end = run.t[-1] if length is None else min(run.t[-1], length)
    check_frames(float(end), fps, speed)
    ffmpeg = ffmpeg_path()
    if path is None:
        path = run.folder / "animation.gif"
    if path.suffix not in (".gif", ".mp4"):
        raise NSBError(f"animation: expected a .gif or .mp4 file, got {path.name}")
    if path.suffix == ".mp4" and ffmpeg is None:
        raise NSBError("MP4 needs ffmpeg: pip install 'nsbcontrol[video]', or write a .gif")
    frame_times = np.arange(0.0, end + 1e-9, speed / fps)
    idx = np.clip(np.searchsorted(run.t, frame_times - 1e-9), 0, len(run.t) - 1)
    dt = float(run.t[1] - run.t[0]) if len(run.t) > 1 else 1.0
    tail = max(1, round(trail / dt))
    colors = robot_colors(run.n)
    fig, ax = new_figure(figsize=(6, 6))
    arena(ax, run, data_bounds(run))
    r = max(run.model.body_radius, 0.01)
    d = run.safety_distance
    bodies = [CirclePatch((0, 0), r, color=c) for c in colors]
    rings = [CirclePatch((0, 0), d / 2, fill=False, color="0.6", lw=0.8) for _ in colors] \
        if d is not None else []
    for patch in (*bodies, *rings):
        ax.add_patch(patch)
    heads = [ax.plot([], [], color="k", lw=1)[0] for _ in colors]
    trails = [ax.plot([], [], color=c, lw=1, alpha=0.7)[0] for c in colors]
    stamp = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=10,
                    bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"})
    ax.set_title(run.mission.name)

    def draw(k: int) -> list[Artist]:
        j = int(idx[k])
        for i in range(run.n):
            x, y, th = run.pose[j, i]
            bodies[i].center = (x, y)
            bodies[i].set_alpha(0.4 if run.failed[j, i] else 1.0)
            if rings:
                rings[i].center = (x, y)
            heads[i].set_data([x, x + 1.6 * r * np.cos(th)], [y, y + 1.6 * r * np.sin(th)])
            a = max(0, j - tail)
            trails[i].set_data(run.pose[a:j + 1, i, 0], run.pose[a:j + 1, i, 1])
        stamp.set_text(f"t = {run.t[j]:5.1f} s")
        return [*bodies, *rings, *heads, *trails, stamp]

    # The arena (obstacles, safety bands, grid) is drawn once; every frame restores it and draws
    # only the moving artists on top (blitting onto the Agg buffer), instead of redrawing it all.
    moving: list[Artist] = [*trails, *rings, *bodies, *heads, stamp]
    for artist in moving:
        artist.set_animated(True)
    fig.set_dpi(DPI_VIDEO)
    canvas = fig.canvas
    assert isinstance(canvas, FigureCanvasAgg)
    canvas.draw()  # type: ignore[no-untyped-call]
    background = canvas.copy_from_bbox(fig.bbox)  # type: ignore[no-untyped-call]
    width, height = canvas.get_width_height()

    def frames() -> Iterator[NDArray[np.uint8]]:
        for k in range(len(frame_times)):
            draw(k)
            canvas.restore_region(background)  # type: ignore[no-untyped-call]
            for artist in moving:
                ax.draw_artist(artist)
            yield np.asarray(canvas.buffer_rgba())[..., :3].copy()  # type: ignore[no-untyped-call]

    tmp = path.with_name(f".tmp-{path.name}")
    if path.suffix == ".mp4":
        import imageio_ffmpeg  # type: ignore[import-untyped,import-not-found,unused-ignore]

        writer = imageio_ffmpeg.write_frames(str(tmp), (width, height), fps=fps, pix_fmt_in="rgb24",
                                             macro_block_size=1, output_params=["-f", "mp4"])
        writer.send(None)
        for frame in frames():
            writer.send(frame.tobytes())
        writer.close()
    else:
        from PIL import Image

        images = [Image.fromarray(f).quantize(colors=64, method=Image.Quantize.MEDIANCUT) for f in frames()]
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                       duration=round(1000 / fps), loop=0)
    tmp.replace(path)
    return path
