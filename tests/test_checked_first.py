"""Bad input on the newest surfaces (issue 34), refused before anything runs or is written:
generalize's options, compare's --figures, an empty --agents, digits that are not ASCII, and
a maze family as large as its documented seed range."""

import gymnasium as gym
import pytest

from soda_bench.cli import main

GENERALIZE = [
    (["--eval-mazes", "500"], "eval_mazes=500 is not allowed; use an integer from 1 to 100"),
    (["--seed", "-1"], "seed=-1 is not allowed"),
    (["--seed", str(2**32)], "SB3 seeds numpy with it"),
    (["--train", "nonsense"], "maze 'nonsense'"),
    (["--test", "random:seed=5..2,size=3x3"], "is empty"),
    (["--soda-mazes", "-1"], "soda_mazes=-1 is not allowed"),
    (["--gng-restart-every", "-3"], "gng_restart_every=-3"),
]


@pytest.mark.parametrize(("extra", "said"), GENERALIZE, ids=[" ".join(c[0]) for c in GENERALIZE])
def test_generalize_checks_every_option_before_it_trains_or_records_them(
    tmp_path, capsys, extra, said
):
    out = tmp_path / "gen"
    assert main(["generalize", "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and said in err, err
    assert not out.exists()  # nothing recorded: the corrected command is not refused


def test_compare_figures_that_is_a_file_is_refused_before_reading(tmp_path, capsys):
    f = tmp_path / "figs"
    f.write_text("mine")
    argv = ["compare", "--results", "published/paper-a2-replay", "--figures", str(f)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "is a file, not a directory" in err and f.read_text() == "mine"


@pytest.mark.parametrize("agents", ["", ",", " , "])
def test_an_empty_agents_list_is_refused(tmp_path, capsys, agents):
    with pytest.raises(SystemExit) as done:
        main(["reproduce", "--preset", "smoke", "--out", str(tmp_path / "o"), "--agents", agents])
    assert done.value.code == 2
    assert "names no agent" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("assignment", "said"),
    [("episodes=１２", "episodes='１２' is not allowed"), ("sarsa.alpha=٠.5", "use a number")],
)
def test_digits_of_other_scripts_are_not_numbers_in_set(tmp_path, capsys, assignment, said):
    argv = ["reproduce", "--preset", "smoke", "--out", str(tmp_path / "o"), "--set", assignment]
    assert main(argv) == 2
    assert said in capsys.readouterr().err


def test_a_family_over_the_whole_documented_seed_range_resets():
    env = gym.make("soda_bench/MazeFamily-v0", layouts=f"random:seed=0..{2**63 - 1},size=3x3")
    _, info = env.reset(seed=0)
    assert info["layout"].startswith("random-s")
    _, info = env.reset(options={"layout": 2**63 - 1})
    assert info["layout"] == f"random-s{2**63 - 1}-3x3-l0-c2"
    env.close()
