"""Offscreen video recording (MuJoCo's renderer) and the interactive passive viewer."""

from __future__ import annotations

import os

import mujoco

from bt_assembly.errors import BtAssemblyError
from bt_assembly.sim.cell import Cell


class VideoRecorder:
    """Captures a frame per call (call once per policy period: 40 fps) and writes an MP4."""

    def __init__(self, cell: Cell, path: str, width: int = 640, height: int = 480) -> None:
        self.path = path
        try:
            self.renderer = mujoco.Renderer(cell.model, height=height, width=width)
        except Exception as exc:  # GL context creation fails without a display/EGL/OSMesa
            raise BtAssemblyError(
                f"--video {path}: no OpenGL context for offscreen rendering ({exc}). Install "
                "an offscreen GL (e.g. apt-get install libosmesa6 and set MUJOCO_GL=osmesa, or "
                "MUJOCO_GL=egl with a GPU driver).") from None
        self.cell = cell
        self.camera = mujoco.MjvCamera()
        self.camera.lookat[:] = cell.hole_pose()[0]
        self.camera.distance = 0.35
        self.camera.azimuth = 135.0
        self.camera.elevation = -20.0
        self.frames: list = []  # type: ignore[type-arg]

    def capture(self) -> None:
        """Renders the cell's current state from the fixed camera and keeps the frame."""
        self.renderer.update_scene(self.cell.data, self.camera)
        self.frames.append(self.renderer.render().copy())

    def close(self) -> None:
        """Writes the captured frames as an MP4 at 40 fps (to a temporary file, then renamed to the
        path) and releases the renderer."""
        import imageio.v2 as imageio

        self.renderer.close()
        tmp = self.path + ".part.mp4"
        imageio.mimwrite(tmp, self.frames, fps=40)
        os.replace(tmp, self.path)


def open_viewer(cell: Cell):  # type: ignore[no-untyped-def]
    """MuJoCo's passive viewer on the cell (needs a display)."""
    try:
        import mujoco.viewer

        return mujoco.viewer.launch_passive(cell.model, cell.data)
    except Exception as exc:
        raise BtAssemblyError(f"--viewer: cannot open a window ({exc}); a display is "
                              "needed (use --video for offscreen recording)") from None
