import json

import pytest

from soda_bench.cli import main
from soda_bench.measure.bench import TARGETS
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
        "medium: vector env copy=False N=16 (per robot-step)",
        "vector env physics geared 10 substeps N=16 (per robot-step)",
        "vector env physics geared 10 substeps N=16 threads=0 (per robot-step)",
    ]
    rows = result["rows"]
    floor = rows[0]["us_per_step"]
    for r in rows:  # every figure of a row derives from its median µs and the floor's
        assert r["steps_per_s"] == pytest.approx(1e6 / r["us_per_step"], rel=1e-12)
        assert r["ratio"] == pytest.approx(r["us_per_step"] / floor, rel=1e-12)
        assert f"{r['variant']:52s} {r['us_per_step']:9.2f} {r['steps_per_s']:11.0f}" in table
    # The target is on the copy=False rows; the default's fresh arrays are shown beside them.
    target = TARGETS["vector env copy=False N="]
    assert [r.get("target") for r in rows] == [None, target, target, None, None, None, None, None]
    for r in rows[1:3]:
        verdict = "ok" if r["ratio"] <= target else "MISS"
        assert f"{r['ratio']:8.3f} {f'≤{target:g} {verdict}':>7s}" in table
