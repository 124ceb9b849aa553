import json

import pytest

from soda_bench.cli import main
from soda_bench.video import count_mp4_frames


def test_video_command_writes_a_decodable_mp4(tmp_path, capsys):
    out = tmp_path / "run.mp4"
    rc = main(["video", "--policy", "random", "--max-steps", "30", "--out", str(out)])
    assert rc == 0 and out.exists()
    assert count_mp4_frames(out) == 31
    summary = json.loads(capsys.readouterr().out.split(": ", 1)[1])
    assert summary["steps"] == 30 and summary["decoded_frames"] == 31


def test_scripted_video_reaches_the_goal(tmp_path, capsys):
    out = tmp_path / "s.mp4"
    assert main(["video", "--policy", "scripted", "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out.split(": ", 1)[1])
    assert summary["success"] and summary["steps"] == 330 and summary["return"] == -329.0


def test_bad_arguments_are_rejected(capsys):
    with pytest.raises(SystemExit):
        main(["video", "--policy", "greedy"])
    assert "invalid choice: 'greedy'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["video", "--max-steps", "0"])
    assert "0 is not allowed" in capsys.readouterr().err
    assert main(["video", "--layout", "nowhere"]) == 2
    assert "unknown layout 'nowhere'" in capsys.readouterr().err


def test_layouts_and_mjcf_commands(capsys):
    assert main(["layouts"]) == 0
    assert "soda_bench/TMaze-v0" in capsys.readouterr().out
    assert main(["mjcf", "--layout", "plus"]) == 0
    xml = capsys.readouterr().out
    assert xml.count("<rangefinder") == 180 and 'model="soda_plus"' in xml


def test_bench_command_prints_and_writes_the_vector_rows(tmp_path, capsys):
    out = tmp_path / "bench.json"
    args = ["bench", "vector", "--steps", "40", "--rounds", "1", "--vector-sizes", "1", "4"]
    assert main([*args, "--json", str(out)]) == 0
    table = capsys.readouterr().out
    assert "vector env copy=False N=4 (per robot-step)" in table and "× floor" in table
    result = json.loads(out.read_text())
    names = [r["variant"] for r in result["rows"]]
    assert names == [
        "mujoco floor (kinematics+collision+180 rays)",
        "vector env copy=False N=1 (per robot-step)",
        "vector env copy=False N=4 (per robot-step)",
        "vector env copy=True N=1 (per robot-step)",
        "vector env copy=True N=4 (per robot-step)",
    ]
    assert result["rows"][0]["ratio"] == 1.0
    assert all(r["us_per_step"] > 0 for r in result["rows"][1:])
    # The target is on the copy=False rows; the default's fresh arrays are shown beside them.
    assert [r.get("target") for r in result["rows"][1:]] == [0.1, 0.1, None, None]
