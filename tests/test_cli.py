import subprocess
import sys

import imageio.v3 as iio
import pytest

from mjrisk import cli, env_ids


def test_scenes_lists_everything(capsys):
    assert cli.main(["scenes"]) == 0
    out = capsys.readouterr().out
    for name in ("OneObstacle", "TwoRooms", "FourRooms", "FlyTrapBig", "point", "dubins", *env_ids()):
        assert name in out


def test_render_writes_a_video(tmp_path, capsys):
    out = tmp_path / "v.mp4"
    code = cli.main(["render", "--env", "mjrisk/TwoRooms-Dubins-v0", "--policy", "random", "--steps", "5",
                     "--out", str(out), "--width", "96", "--height", "96"])
    assert code == 0 and "5 steps" in capsys.readouterr().out
    assert len(iio.imread(out, plugin="FFMPEG", index=None)) == 6


def test_render_custom_maze_gif(tmp_path):
    maze = tmp_path / "maze.txt"
    maze.write_text("S..#\n...#\n...G\n")
    out = tmp_path / "v.gif"
    assert cli.main(["render", "--env", "mjrisk/Maze-Point-v0", "--maze-map", str(maze), "--out", str(out),
                     "--width", "64", "--height", "64"]) == 0
    assert out.exists()


def test_errors_are_reported_not_raised(tmp_path, capsys):
    assert cli.main(["render", "--env", "mjrisk/Nope-v0", "--out", str(tmp_path / "x.mp4")]) == 2
    assert "Nope" in capsys.readouterr().err
    binary = tmp_path / "maze.bin"
    binary.write_bytes(b"S..\x80G\n")
    assert cli.main(["render", "--env", "mjrisk/Maze-Point-v0", "--maze-map", str(binary),
                     "--out", str(tmp_path / "m.mp4")]) == 2
    assert "--maze-map" in capsys.readouterr().err and not (tmp_path / "m.mp4").exists()
    binary.unlink()
    with pytest.raises(SystemExit) as exit_:  # a usage error: one line, exit status 2, before any work
        cli.main(["render", "--out", str(tmp_path / "x.avi"), "--steps", "1"])
    assert exit_.value.code == 2 and ".mp4 or .gif" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_console_script_entry_point():
    done = subprocess.run([sys.executable, "-m", "mjrisk.cli", "scenes"], capture_output=True, text=True, check=True)
    assert "mjrisk/FlyTrapBig-Dubins-v0" in done.stdout
