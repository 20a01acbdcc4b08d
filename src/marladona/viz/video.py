"""GIF and MP4 of a recorded game (imageio; MP4 needs the ``imageio-ffmpeg`` package)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np


def mp4_available() -> bool:
    """Whether imageio can write MP4 here (the ``imageio-ffmpeg`` package with its ffmpeg binary)."""
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return False
    return True


MP4_MISSING = "MP4 skipped: imageio-ffmpeg is not installed (pip install imageio-ffmpeg); the GIF was written"
"""The message when MP4 cannot be written."""


def write_gif(path: str | os.PathLike, images: Sequence[np.ndarray], fps: float) -> str:
    """An endlessly looping GIF of ``images`` at ``fps`` frames per second; returns the path."""
    import imageio.v3 as iio

    path = os.fspath(path)
    tmp = path + ".tmp.gif"
    iio.imwrite(tmp, np.stack(images), extension=".gif", duration=1000.0 / fps, loop=0)
    os.replace(tmp, path)
    return path


def write_mp4(path: str | os.PathLike, images: Sequence[np.ndarray], fps: float) -> str | None:
    """An H.264 MP4 of ``images``; returns the path, or ``None`` when imageio-ffmpeg is missing."""
    if not mp4_available():
        return None
    import imageio.v2 as iio2

    path = os.fspath(path)
    tmp = path + ".tmp.mp4"
    with iio2.get_writer(tmp, format="FFMPEG", fps=fps, codec="libx264", quality=6, macro_block_size=16) as w:
        for img in images:
            w.append_data(img)
    os.replace(tmp, path)
    return path
