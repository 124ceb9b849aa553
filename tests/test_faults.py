"""Faults end cleanly: Ctrl-C, a failing or killed worker, two writers on one directory,
damaged stores, outputs that cannot be written, experiments of SB3 agents only. Slow: many
``kill -9``s at random moments, and a soak."""

import os
import random
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from experiment_helpers import TINY, episodes_in, rows, tiny

from soda_bench.cli import main
from soda_bench.errors import RunFailed, StoreError
from soda_bench.experiments.records.check import check
from soda_bench.experiments.records.runs import DB_NAME, play_batch
from soda_bench.experiments.running import driver
from soda_bench.experiments.running.runner import reproduce

EPISODES = 40  # a run long enough to be caught midway by a signal
ROOT = Path(__file__).parent.parent


def cli(out, cache, *, workers=2, episodes=EPISODES, extra=()):
    args = [sys.executable, "-m", "soda_bench.cli", "reproduce", "--preset", "smoke"]
    args += ["--out", str(out), "--cache", str(cache), "--quiet", "--workers", str(workers)]
    sets = {**TINY, "episodes": episodes}
    args += [f"--set={k}={v}" for k, v in sets.items() if k != "name"]
    return [*args, *extra]


def start(args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        args,
        env=env,
        start_new_session=True,  # its own process group: signals reach it and its workers
        # A shell's background job ignores SIGINT, and the child would inherit that: give it
        # the default, so that Python turns SIGINT into KeyboardInterrupt as in a terminal.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for(proc, db, episodes, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if episodes_in(db) >= episodes:
            return
        time.sleep(0.05)
    assert proc.poll() is None, "the experiment ended before the fault could be injected"
    raise AssertionError(f"no {episodes} episodes within {timeout} s")


def group(pgid):
    out = subprocess.run(["pgrep", "-g", str(pgid)], capture_output=True, text=True).stdout
    return out.split()


@pytest.fixture(scope="module")
def whole(tmp_path_factory, cache):
    """The uninterrupted experiment every faulty one must end equal to."""
    out = tmp_path_factory.mktemp("whole")
    reproduce(tiny(episodes=EPISODES), out, cache_dir=cache, progress=False, outputs=False)
    return out


# ---------------------------------------------------------------- signals and workers
def test_ctrl_c_stops_every_worker_at_once_and_the_same_command_resumes(cache, whole, tmp_path):
    out = tmp_path / "out"
    proc = start(cli(out, cache))
    wait_for(proc, out / DB_NAME, 6)
    t = time.perf_counter()
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
    _, err = proc.communicate(timeout=30)
    stopped = time.perf_counter() - t
    assert proc.returncode == 130
    lines = err.strip().splitlines()
    assert len(lines) == 1, err  # one line, no traceback
    assert "interrupted:" in lines[0] and "of 4 runs complete; run the same command" in lines[0]
    assert stopped < 10, stopped  # ~0.5 s here; the bound only catches a hang
    time.sleep(0.3)
    assert group(proc.pid) == []  # no worker left behind
    again = subprocess.run(cli(out, cache), capture_output=True, text=True)
    assert again.returncode == 0, again.stderr[-2000:]
    assert rows(out) == rows(whole)


def test_three_ctrl_cs_leave_no_process_behind(cache, tmp_path):
    out = tmp_path / "out"
    proc = start(cli(out, cache))
    wait_for(proc, out / DB_NAME, 4)
    for _ in range(3):
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(0.05)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "Traceback" not in err
    time.sleep(0.3)
    assert group(proc.pid) == []


def test_a_killed_worker_fails_the_experiment_naming_the_run_and_the_cause(cache, whole, tmp_path):
    out = tmp_path / "out"
    proc = start(cli(out, cache))
    wait_for(proc, out / DB_NAME, 4)
    workers = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True)
    victim = int(workers.stdout.split()[0])
    os.kill(victim, signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert f"failed: its worker process (pid {victim}) was killed by SIGKILL" in lines[0]
    assert "run A" in lines[0] and "run the same command to resume" in lines[0]
    assert (out / "logs" / "errors.log").is_file()
    again = subprocess.run(cli(out, cache), capture_output=True, text=True)
    assert again.returncode == 0, again.stderr[-2000:]
    assert rows(out) == rows(whole)


def _fail_one_run(batch, report):
    if batch.spec.run_id == "A0-g0-r0":
        raise ZeroDivisionError("an injected fault")
    return play_batch(batch, report)


def test_the_first_failing_run_cancels_queued_runs_and_is_named(
    cache, whole, tmp_path, monkeypatch
):
    # Workers are forked from this process, so they run the patched job.
    monkeypatch.setattr(driver, "play_batch", _fail_one_run)
    out = tmp_path / "out"
    with pytest.raises(RunFailed) as info:
        reproduce(tiny(episodes=EPISODES, workers=1), out, cache_dir=cache, progress=False)
    msg = str(info.value)
    assert msg.startswith("run A0-g0-r0 failed: ZeroDivisionError: an injected fault")
    assert f"traceback in {out / 'logs' / 'errors.log'}" in msg
    assert "ZeroDivisionError" in (out / "logs" / "errors.log").read_text()
    started = {r[0]: r[1] for r in sqlite3.connect(out / DB_NAME).execute(
        "SELECT run_id, episodes_done FROM runs")}  # fmt: skip
    # One worker: A0-g0-r0 went first and failed; no queued run started after it.
    assert started == dict.fromkeys(started, 0)
    monkeypatch.undo()
    reproduce(tiny(episodes=EPISODES, workers=1), out, cache_dir=cache, progress=False,
              outputs=False)  # fmt: skip
    assert rows(out) == rows(whole)


@pytest.mark.parametrize("backend", ["local", "ray"])
def test_a_damaged_checkpoint_fails_its_run_by_name_and_check_repairs_it(
    backend, cache, whole, tmp_path
):
    if backend == "ray":
        pytest.importorskip("ray")
    out = tmp_path / "out"
    shutil.copytree(whole, out)
    with sqlite3.connect(out / DB_NAME) as c:
        c.execute("DELETE FROM episodes WHERE run_id = 'A1-g0-r1' AND episode >= 20")
        c.execute(
            "UPDATE runs SET finished = NULL, episodes_done = 20, checkpoint = ? "
            "WHERE run_id = 'A1-g0-r1'",
            (b"\x00garbage",),
        )
    cfg = tiny(episodes=EPISODES, backend=backend, workers=2)
    with pytest.raises(RunFailed, match=r"run A1-g0-r1 failed: StoreError: .*checkpoint of run"):
        reproduce(cfg, out, cache_dir=cache, progress=False, outputs=False)
    result = check(out)
    assert not result.ok and list(result.bad_runs) == ["A1-g0-r1"]
    assert "checkpoint is damaged" in result.bad_runs["A1-g0-r1"]
    assert check(out, repair=True).repaired == ["A1-g0-r1"]
    assert check(out).ok
    reproduce(cfg, out, cache_dir=cache, progress=False, outputs=False)
    assert rows(out) == rows(whole)


def test_a_second_process_on_the_same_directory_is_refused_at_once(cache, tmp_path, capsys):
    out = tmp_path / "out"
    proc = start(cli(out, cache, episodes=400))
    try:
        wait_for(proc, out / DB_NAME, 1)
        t = time.perf_counter()
        args = ["reproduce", "--preset", "smoke", "--out", str(out), "--cache", str(cache)]
        assert main(args) == 2
        assert time.perf_counter() - t < 30  # refused, not run into an IntegrityError
        err = capsys.readouterr().err
        assert f"results directory is in use by PID {proc.pid}" in err
        assert len(err.strip().splitlines()) == 1
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    # The kernel dropped the dead holder's lock: the directory is usable again at once.
    from soda_bench.experiments.records.store import DirectoryLock

    with DirectoryLock(out):
        pass


# ---------------------------------------------------------------- damaged stores
def _truncate(db):
    data = db.read_bytes()
    db.write_bytes(data[: len(data) // 3])


def _garbage_pages(db):
    data = bytearray(db.read_bytes())
    rng = random.Random(0)
    for page in range(2, len(data) // 4096):
        data[page * 4096 : (page + 1) * 4096] = rng.randbytes(4096)
    db.write_bytes(bytes(data))


def _garbage_header(db):
    data = bytearray(db.read_bytes())
    data[:100] = b"\xff" * 100
    db.write_bytes(bytes(data))


def _sql(statement):
    def damage(db):
        with sqlite3.connect(db) as c:
            c.execute(statement)

    return damage


DAMAGE = {
    "truncated": _truncate,
    "garbage-pages": _garbage_pages,
    "garbage-header": _garbage_header,
    "garbage-checkpoint": _sql("UPDATE runs SET checkpoint = X'00ff00' WHERE condition = 'A1'"),
    "garbage-gng": _sql("UPDATE artifacts SET value = X'00ff00' WHERE name = 'gng-0.npz'"),
    "bad-config-json": _sql("UPDATE meta SET value = '{\"episodes\": ' WHERE key = 'config'"),
    "missing-episodes": _sql("DELETE FROM episodes WHERE run_id = 'A0-g0-r1' AND episode > 30"),
    "not-a-store": lambda db: db.write_bytes(b"just some text, not SQLite at all\n" * 100),
}


@pytest.mark.parametrize("command", ["report", "plot", "compare", "reproduce", "check"])
@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_a_damaged_store_gives_one_line_naming_the_file(
    damage, command, whole, cache, tmp_path, capsys
):
    out = tmp_path / "out"
    shutil.copytree(whole, out)
    for wal in out.glob(f"{DB_NAME}-*"):  # the damage goes to the main file itself
        wal.unlink()
    DAMAGE[damage](out / DB_NAME)
    args = {
        "report": ["report", "--results", str(out), "--no-video"],
        "plot": ["plot", "--results", str(out)],
        "compare": ["compare", "--results", str(out), "--no-plots"],
        "check": ["check", "--results", str(out)],
        "reproduce": ["reproduce", "--preset", "smoke", "--out", str(out), "--cache", str(cache)]
        + [f"--set={k}={v}" for k, v in {**TINY, "episodes": EPISODES}.items() if k != "name"],
    }[command]
    code = main(args)
    captured = capsys.readouterr()
    if command == "check":
        assert code == 1, captured.out
        assert "problem:" in captured.out or "run A" in captured.out
        assert "  recover: " in captured.out  # and says how
        return
    if command == "compare" and damage in ("garbage-checkpoint", "garbage-gng"):
        # It reads only the episodes, which are whole: its figures need neither.
        assert code == 0 and "IQM success" in captured.out
        return
    assert code == 2, (captured.out, captured.err)
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    assert str(out) in lines[0]  # names the file (or its directory)


def test_check_finds_nothing_wrong_with_a_whole_store(whole, capsys):
    assert main(["check", "--results", str(whole)]) == 0
    out = capsys.readouterr().out
    assert "4 runs (4 finished)" in out and f"{4 * EPISODES} episodes" in out and "ok:" in out


def test_check_repairs_missing_episodes_and_reproduce_redoes_those_runs(
    whole, cache, tmp_path, capsys
):
    out = tmp_path / "out"
    shutil.copytree(whole, out)
    DAMAGE["missing-episodes"](out / DB_NAME)
    assert main(["check", "--results", str(out)]) == 1
    text = capsys.readouterr().out
    assert "run A0-g0-r1: 31 episode rows for 40 episodes committed" in text
    assert "--repair" in text
    assert main(["check", "--results", str(out), "--repair"]) == 0
    assert "reset 1 run(s) (A0-g0-r1)" in capsys.readouterr().out
    reproduce(tiny(episodes=EPISODES), out, cache_dir=cache, progress=False, outputs=False)
    assert rows(out) == rows(whole)


def test_reports_of_a_directory_without_a_store_say_so(tmp_path, capsys):
    for command in ("report", "plot", "compare", "check"):
        assert main([command, "--results", str(tmp_path / "nothing")]) == 2
        err = capsys.readouterr().err
        assert "no results store here" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "nothing").exists()  # a reader creates nothing


# ---------------------------------------------------------------- outputs that cannot be written
def _unwritable_out(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    return {
        "a file": (blocker, "is a file, not a directory"),
        "under a file": (blocker / "sub", "cannot be created"),
        "on a read-only filesystem": (Path("/proc/soda-bench-out"), "cannot be created"),
    }


@pytest.mark.parametrize("case", ["a file", "under a file", "on a read-only filesystem"])
def test_an_out_or_cache_that_cannot_be_written_is_refused_before_any_run(
    case, cache, tmp_path, capsys
):
    bad, message = _unwritable_out(tmp_path)[case]
    base = ["reproduce", "--preset", "smoke", "--set", "gng_steps=1234"]  # a GNG to train
    assert main([*base, "--out", str(bad), "--cache", str(cache)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and message in err and len(err.strip().splitlines()) == 1
    out = tmp_path / "out"
    assert main([*base, "--out", str(out), "--cache", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "GNG cache directory" in err and message in err, err
    assert episodes_in(out / DB_NAME) == 0  # refused before any run started


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_a_read_only_results_directory_is_refused(cache, tmp_path, capsys):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        assert main(["reproduce", "--preset", "smoke", "--out", str(out)]) == 2
        assert "is not writable" in capsys.readouterr().err
    finally:
        out.chmod(0o755)


def test_a_store_that_became_read_only_is_a_store_error():
    from soda_bench.experiments.records.store import _store_error

    readonly = sqlite3.OperationalError("attempt to write a readonly database")
    err = _store_error(Path("x/results.sqlite"), readonly)
    assert isinstance(err, StoreError)
    assert str(err).startswith("x/results.sqlite: cannot be written")


# ---------------------------------------------------------------- any subset of agents
def test_an_experiment_of_sb3_agents_only_gets_its_figures_and_report(cache, tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "out"
    args = ["reproduce", "--preset", "smoke", "--agents", "dqn", "--out", str(out)]
    # dqn steps 16 robots side by side (baselines/dqn.yml): a budget for an episode each
    args += ["--cache", str(cache), "--quiet", "--set", "budget_steps=3400"]
    args += ["--set", "max_episode_steps=200", "--set", "gng_steps=3000"]
    assert main(args) == 0, capsys.readouterr().err
    assert "| dqn | 2 |" in (out / "report.md").read_text()
    assert main(["plot", "--results", str(out)]) == 0
    figures = {p.name for p in (out / "figures").iterdir()}
    assert {"fig3_prototypes.png", "fig4_rewards.png", "fig5_completion.png"} <= figures
    assert main(["compare", "--results", str(out), "--no-plots"]) == 0
    assert "dqn" in capsys.readouterr().out


# ---------------------------------------------------------------- slow: many kills, a soak
@pytest.mark.slow
def test_twenty_kill_minus_9s_at_random_moments_lose_and_duplicate_nothing(cache, tmp_path):
    """kill -9 of the whole process group during GNG training, runs and outputs, one worker
    kill, a Ctrl-C and a second process: the final store is the uninterrupted one."""
    fresh_cache = tmp_path / "cache"  # GNG training is among the moments hit
    out = tmp_path / "out"
    whole_out = tmp_path / "whole"
    episodes = 120
    reproduce(tiny(episodes=episodes), whole_out, cache_dir=cache, progress=False)
    args = cli(out, fresh_cache, episodes=episodes)
    proc = start(args)  # a worker killed (GNG training first: a fresh cache) ...
    wait_for(proc, out / DB_NAME, 2)
    child = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True)
    os.kill(int(child.stdout.split()[0]), signal.SIGKILL)
    assert proc.wait() == 1
    proc = start(args)  # ... Ctrl-C, with a second process refused meanwhile ...
    wait_for(proc, out / DB_NAME, episodes_in(out / DB_NAME) + 2)
    second = subprocess.run(args, capture_output=True, text=True)
    assert second.returncode == 2 and "in use by PID" in second.stderr
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait() == 130
    rng = random.Random(1)  # ... then kill -9s of the whole group at random moments
    kills = 0
    while kills < 20:
        proc = start(args)
        time.sleep(rng.uniform(0.5, 6.0))
        if proc.poll() is not None:
            assert proc.returncode == 0, proc.stderr.read()[-2000:]
            shutil.rmtree(out)  # it finished: start over so that every kill lands mid-run
            continue
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        kills += 1
    final = subprocess.run(args, capture_output=True, text=True)
    assert final.returncode == 0, final.stderr[-2000:]
    assert rows(out) == rows(whole_out)
    assert check(out).ok


@pytest.mark.slow
def test_soak_the_quick_preset_twice_into_one_directory_without_memory_growth(tmp_path):
    """The quick preset, then the same command again (all resumed: nothing to do but the
    outputs), the driver's peak RSS sampled each time: the second must not grow."""
    import resource

    out = tmp_path / "quick"
    args = [sys.executable, "-m", "soda_bench.cli", "reproduce", "--preset", "quick"]
    args += ["--out", str(out), "--quiet"]
    peaks = []
    for _ in range(2):
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        done = subprocess.run(args, capture_output=True, text=True)
        assert done.returncode == 0, done.stderr[-2000:]
        peaks.append(max(before, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss))
    assert peaks[1] <= peaks[0] * 1.05, peaks
    assert check(out).ok
