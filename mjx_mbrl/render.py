"""Offscreen rendering of saved rollouts (host side only, never inside jit)."""

from __future__ import annotations

import numpy as np

GL_HINT = ("offscreen rendering needs an OpenGL context: install EGL (apt-get install libegl1 "
           "libegl-mesa0 libgl1-mesa-dri) and set MUJOCO_GL=egl, or pass --no-video")


class RenderError(RuntimeError):
    """No GL context could be made; the message says how to get one."""


def render_frames(mj_model, qpos, *, every: int = 1, height: int = 480, width: int = 640,
                  camera: str = "track") -> list[np.ndarray]:
    """qpos: (T, nq) -> RGB frames of every `every`-th state, from the robot-following camera."""
    import mujoco

    try:
        renderer = mujoco.Renderer(mj_model, height=height, width=width)
    except Exception as e:  # the GL backends raise various types
        raise RenderError(f"{GL_HINT} ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})") from None
    data = mujoco.MjData(mj_model)
    frames = []
    with renderer:
        for q in np.asarray(qpos)[::every]:
            data.qpos[:] = q
            mujoco.mj_forward(mj_model, data)
            renderer.update_scene(data, camera=camera)
            frames.append(renderer.render().copy())
    return frames


def write_video(path, frames, fps: float) -> None:
    import imageio_ffmpeg
    import mediapy

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    mediapy.write_video(str(path), frames, fps=fps)


def render_rollout(path, mj_model, qpos, control_dt: float, fps: int = 30, **kw) -> int:
    """Write an MP4 of a rollout at real-time speed; returns the number of frames."""
    every = max(1, int(round(1.0 / (fps * control_dt))))
    frames = render_frames(mj_model, qpos, every=every, **kw)
    write_video(path, frames, fps=1.0 / (every * control_dt))
    return len(frames)
