"""Videos written by the package read back with the pinned mediapy; `render` takes only rollouts."""

import numpy as np


def test_written_video_reads_back(tmp_path):
    import imageio_ffmpeg
    import mediapy

    from mjx_mbrl.io.render import read_video, write_video

    # 12 frames of 64 x 48 whose brightness ramps: count, size and content must survive the round trip
    frames = np.stack([np.full((48, 64, 3), 20 * i, np.uint8) for i in range(12)])
    path = tmp_path / "ramp.mp4"
    write_video(path, frames, fps=30)
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())  # what a notebook user does
    back = mediapy.read_video(str(path))
    assert back.shape == frames.shape
    np.testing.assert_allclose(back.reshape(12, -1).mean(1), frames.reshape(12, -1).mean(1), atol=3)
    assert read_video(path).shape == frames.shape


def test_render_refuses_what_is_not_a_rollout(smoke_run, tmp_path, capsys):
    """A run's other files (JSON lines, a PNG, an npz without episodes) are refused in one line."""
    from mjx_mbrl.cli import main as cli

    out = smoke_run[0]
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    for f in (out / "metrics.jsonl", out / "gait.png", tmp_path / "other.npz"):
        assert cli.main(["render", str(f), "--out", str(tmp_path / "x.mp4")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "is not a saved rollout" in err[0], err
    assert not (tmp_path / "x.mp4").exists()


def test_a_damaged_rollout_is_refused_in_one_line_naming_it(smoke_run, tmp_path, capsys):
    """A rollout file cut short, or with one flipped byte inside an array (same size): one line
    naming the file, exit 2, no video."""
    from mjx_mbrl.cli import main as cli

    data = (smoke_run[0] / "rollout_latest.npz").read_bytes()
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0xFF
    for name, content in (("cut.npz", data[: len(data) // 2]), ("flipped.npz", bytes(flipped))):
        (tmp_path / name).write_bytes(content)
        assert cli.main(["render", str(tmp_path / name), "--out", str(tmp_path / "x.mp4")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and str(tmp_path / name) in err[0] and "damaged" in err[0], err
    assert not (tmp_path / "x.mp4").exists()
