"""Offscreen rendering of saved rollouts (host side only, never inside jit)."""

from __future__ import annotations

import numpy as np
from mjx_mbrl.core.config import ASSET, Config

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


def _mediapy():
    """mediapy using the ffmpeg binary of the imageio-ffmpeg wheel (no system ffmpeg needed)."""
    import imageio_ffmpeg
    import mediapy

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    return mediapy


def write_video(path, frames, fps: float) -> None:
    _mediapy().write_video(str(path), frames, fps=fps)


def read_video(path):
    """An MP4 back as frames (T, H, W, 3) uint8: `mediapy.read_video` with the bundled ffmpeg."""
    return _mediapy().read_video(str(path))


def render_rollout(path, mj_model, qpos, control_dt: float, fps: int = 30, **kw) -> int:
    """Write an MP4 of a rollout at real-time speed; returns the number of frames."""
    every = max(1, int(round(1.0 / (fps * control_dt))))
    frames = render_frames(mj_model, qpos, every=every, **kw)
    write_video(path, frames, fps=1.0 / (every * control_dt))
    return len(frames)


def render_or_warn(path, mj_model, qpos, control_dt: float) -> bool:
    """render_rollout, or (no GL context) one line on stderr saying how to get one; True if written."""
    import sys

    try:
        render_rollout(path, mj_model, qpos, control_dt)
        return True
    except RenderError as e:
        print(f"mjx-mbrl: {e}", file=sys.stderr)
        return False


def open_rollout(path) -> dict:
    """A saved rollout file (`results.save_rollout`'s npz) as its arrays, every one read (so a
    truncated or altered file is found here); ValueError in one line naming the file for anything
    else."""
    import zipfile
    import zlib

    try:
        data = np.load(path, allow_pickle=False)
    except zipfile.BadZipFile as e:
        raise ValueError(f"{path} is damaged (truncated or not a whole npz file: {e})") from None
    except (ValueError, OSError, EOFError):
        data = None
    if not isinstance(data, np.lib.npyio.NpzFile) or not {"qpos", "length"} <= set(data.files):
        raise ValueError(f"{path} is not a saved rollout (the rollout_latest.npz of train, zero-shot or "
                         f"baseline, or a sweep's rollout file)")
    try:
        with data:
            return {k: data[k] for k in data.files}
    except (zipfile.BadZipFile, zlib.error, ValueError, OSError, EOFError) as e:
        raise ValueError(f"{path} is damaged ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''})") from None


def saved_episode(path, seed: int = 0, episode: int = -1):
    """qpos (T + 1, nq) of one run's episode in a saved rollout file, up to its last valid step."""
    data = open_rollout(path)
    qpos, length = data["qpos"], data["length"]
    if not (-qpos.shape[0] <= seed < qpos.shape[0] and -qpos.shape[1] <= episode < qpos.shape[1]):
        raise ValueError(f"{path} holds {qpos.shape[0]} seed(s) x {qpos.shape[1]} episode(s); "
                         f"no seed {seed} episode {episode}")
    return qpos[seed, episode, : int(length[seed, episode]) + 1]


SAVED_FPS = 30  # a saved rollout's video: at most this many frames a second, at real-time speed


def render_saved(path, out, seed: int = 0, episode: int = -1, compare=None, compare_seed: int | None = None) -> int:
    """Render one episode of a saved rollout (`rollout_latest.npz` of train or zero-shot, a sweep's
    rollout files) to MP4 at real-time speed; with `compare`, the same episode of a second rollout
    (run `compare_seed`, default `seed`; `compare` may be `path` itself) side by side."""
    import mujoco


    data = open_rollout(path)
    model = mujoco.MjModel.from_xml_path(str(data["xml_path"]) if "xml_path" in data else str(ASSET))
    dt = float(data["control_dt"]) if "control_dt" in data else Config().robot.control_dt
    every = max(1, int(round(1.0 / (SAVED_FPS * dt))))
    videos = []
    picks = [(path, seed)] + ([(compare, seed if compare_seed is None else compare_seed)] if compare else [])
    for p, s in picks:
        videos.append(render_frames(model, saved_episode(p, s, episode), every=every))
    n = max(len(v) for v in videos)
    frames = [np.concatenate([v[min(i, len(v) - 1)] for v in videos], axis=1) for i in range(n)]
    write_video(out, frames, fps=1.0 / (every * dt))
    return len(frames)
