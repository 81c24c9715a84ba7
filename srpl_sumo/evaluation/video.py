"""Episode videos: frames of `render_mode="rgb_array"` to MP4 (imageio's ffmpeg) or, without an encoder, GIF.

File names say what happened: `<scenario>_ep<k>_<outcome>.mp4`, outcome one of `success`, `out-of-road`,
`timeout`, `sim-error`, with `-crash` appended when the ego hit something on the way.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

OUTCOMES = ("success", "out-of-road", "timeout", "sim-error")


def episode_outcome(episode: Mapping[str, Any], simulation_error: str = "") -> str:
    """One word for how an episode ended (the env's `info["episode_summary"]`), `-crash` when it crashed."""
    if simulation_error:
        word = "sim-error"
    elif episode.get("success"):
        word = "success"
    elif episode.get("out_of_road"):
        word = "out-of-road"
    else:
        word = "timeout"
    return word + ("-crash" if int(episode.get("crash_steps", 0) or 0) > 0 else "")


def safe_name(text: str) -> str:
    """A file-name-safe form of a scenario id (letters, digits, `.`, `_`, `-`)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", str(text)).strip("._") or "scenario"


def video_encoder() -> str | None:
    """Path of the ffmpeg that imageio uses, or None where none is installed (then videos are GIFs)."""
    try:
        import imageio_ffmpeg

        exe = imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError, OSError):
        return None
    return exe if exe and os.path.exists(exe) else None


def write_video(frames: Sequence[np.ndarray], stem: str | os.PathLike, fps: float = 10.0,
                fmt: str | None = None) -> Path:
    """Write `frames` (each H x W x 3 uint8) to `stem`.mp4, or `stem`.gif (`fmt="gif"` or no encoder).

    Written to a temporary name and renamed, so a reader never sees half a video.
    """
    if not frames:
        raise ValueError(f"{stem}: frames: no frame to write")
    fmt = fmt or ("mp4" if video_encoder() else "gif")
    if fmt not in ("mp4", "gif"):
        raise ValueError(f"{stem}: fmt: must be 'mp4' or 'gif', got {fmt!r}")
    path = Path(f"{os.fspath(stem)}.{fmt}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.{fmt}")
    try:
        if fmt == "mp4":
            import imageio.v2 as imageio

            # yuv420p and even sizes: what browsers and players decode
            with imageio.get_writer(tmp, format="FFMPEG", fps=fps, codec="libx264", quality=7,
                                    pixelformat="yuv420p", macro_block_size=2, ffmpeg_log_level="error") as w:
                for f in frames:
                    w.append_data(np.asarray(f, dtype=np.uint8))
        else:
            from PIL import Image

            images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
            images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                           duration=int(round(1000.0 / fps)), loop=0)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_video(path: str | os.PathLike) -> list[np.ndarray]:
    """Frames (H x W x 3 uint8) of an MP4 (through imageio's ffmpeg) or GIF (Pillow)."""
    path = Path(path)
    if path.suffix.lower() == ".gif":
        from PIL import Image, ImageSequence

        with Image.open(path) as im:
            return [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)]
    import imageio.v2 as imageio

    with imageio.get_reader(path, format="FFMPEG") as r:
        return [np.asarray(f)[..., :3] for f in r]
