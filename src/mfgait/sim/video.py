"""Headless video of a trial (GIF via Pillow, MP4 via imageio + ffmpeg if installed).

Rendering needs an OpenGL backend chosen by ``MUJOCO_GL`` *before* mujoco is imported: ``egl`` (GPU or
Mesa EGL; works on these machines) or ``osmesa`` (software; ``apt-get install libosmesa6``). ``mfgait.sim``
sets ``MUJOCO_GL=egl`` unless it is already set. MP4 needs ``pip install 'mfgait[video]'``.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from mfgait.errors import MfgaitError


class VideoError(MfgaitError):
    """A video cannot be rendered or written (no GL backend, unknown format, missing encoder)."""


class Recorder:
    """Collects frames of a trial: call :meth:`frame` every control tick; keeps one frame per ``every`` ticks."""

    def __init__(self, model: mujoco.MjModel, width: int = 480, height: int = 360, fps: int = 25,
                 control_dt: float = 0.01) -> None:
        try:
            self.renderer = mujoco.Renderer(model, height, width)
        except Exception as exc:  # no GL context: tell the user what to install
            raise VideoError(
                f"cannot render (MUJOCO_GL={__import__('os').environ.get('MUJOCO_GL', '')!r}): {exc}; run with "
                "MUJOCO_GL=egl (needs libegl1) or MUJOCO_GL=osmesa (needs libosmesa6)") from None
        self.every = max(1, int(round(1.0 / (fps * control_dt))))
        self.fps = fps
        self.frames: list[np.ndarray] = []
        self._count = 0
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
        self.camera.distance = 1.6
        self.camera.azimuth = 135.0
        self.camera.elevation = -15.0

    def frame(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if self._count % self.every == 0:
            self.renderer.update_scene(data, self.camera)
            self.frames.append(self.renderer.render().copy())
        self._count += 1

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        if not self.frames:
            raise VideoError(f"{path}: no frames recorded")
        suffix = path.suffix.lower()
        if suffix == ".gif":
            from PIL import Image

            imgs = [Image.fromarray(f) for f in self.frames]
            imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(1000 / self.fps), loop=0)
        elif suffix == ".mp4":
            try:
                import imageio.v2 as imageio
            except ImportError:
                raise VideoError(f"{path}: MP4 needs imageio and imageio-ffmpeg (pip install 'mfgait[video]'); "
                                 "or write a .gif") from None
            imageio.mimwrite(path, self.frames, fps=self.fps)
        else:
            raise VideoError(f"{path}: unknown video format {suffix!r}; use .gif or .mp4")
        return path

    def close(self) -> None:
        self.renderer.close()
