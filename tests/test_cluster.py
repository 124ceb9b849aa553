"""The runner on a real multi-node Ray cluster, on this machine: a head and a second node
(``ray start``, each with its own temp dir and resources), the driver in a directory no
worker can see, and node loss mid-run; drivers that the cluster refuses. Slow: a cluster takes
a while to start.

Ray authenticates with a token by default (2.61: `ray start` refuses to start without one), so
the cluster gets one of its own, as docs/cluster.md says to: generated once, on every node and
the driver through RAY_AUTH_TOKEN_PATH, with a fresh HOME (no ~/.ray/auth_token to lean on)."""

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from experiment_helpers import TINY, episodes_in, rows, tiny

from soda_bench.experiments.records.check import check
from soda_bench.experiments.records.runs import DB_NAME
from soda_bench.experiments.running.runner import reproduce

RAY = Path(sys.executable).parent / "ray"
EPISODES = 150  # a few dozen batches a run: the node dies with batches still to play


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _raylet_of(resource):
    """The pid of the raylet whose node has the custom resource ``resource``."""
    out = subprocess.run(["pgrep", "-af", "raylet/raylet"], capture_output=True, text=True)
    for line in out.stdout.splitlines():
        if f"static_resource_list={resource},1" in line:
            return int(line.split()[0])
    return None


def _cluster_env(tmp_path):
    """A fresh HOME and a token of the cluster's own, for the nodes and the driver."""
    home = tmp_path / "home"
    home.mkdir(exist_ok=True)
    token = tmp_path / "ray_token"
    if not token.exists():
        done = subprocess.run(
            [str(RAY), "get-auth-token", "--generate"],
            env={**os.environ, "HOME": str(home)},
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert done.returncode == 0, done.stderr[-2000:]
        (home / ".ray" / "auth_token").rename(token)  # only where RAY_AUTH_TOKEN_PATH says
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    return {**env, "HOME": str(home), "RAY_AUTH_TOKEN_PATH": str(token)}


@pytest.fixture
def cluster(tmp_path, monkeypatch):
    pytest.importorskip("ray")
    import ray

    ray.shutdown()  # no instance of this process's own in the way
    env = _cluster_env(tmp_path)
    for k in [k for k in os.environ if k.startswith("RAY_")]:
        monkeypatch.delenv(k)
    monkeypatch.setenv("HOME", env["HOME"])  # and the local run beside it: no token in ~
    monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", env["RAY_AUTH_TOKEN_PATH"])
    # Ray's sockets live under its temp dir, and a Unix socket path has at most 107 bytes.
    short = Path(tempfile.mkdtemp(prefix="sb-ray-", dir="/tmp"))
    port = _free_port()
    address = f"127.0.0.1:{port}"
    common = ["--num-cpus=1", "--disable-usage-stats"]
    client_port = _free_port()
    head = [str(RAY), "start", "--head", f"--port={port}", "--include-dashboard=false"]
    head += [f"--ray-client-server-port={client_port}"]
    head += [f"--temp-dir={short / 'head'}", '--resources={"head": 1}', *common]
    node = [str(RAY), "start", f"--address={address}", f"--temp-dir={short / 'node'}"]
    node += ['--resources={"node_b": 1}', *common]
    try:
        for cmd in (head, node):
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=env)
            # ray start says what failed on stdout as well (the token), with exit code 0
            assert done.returncode == 0 and "Error" not in done.stdout, done.stdout + done.stderr
        yield {"address": address, "client": f"ray://127.0.0.1:{client_port}", "env": env}
    finally:
        subprocess.run([str(RAY), "stop", "--force"], capture_output=True, timeout=120, env=env)
        shutil.rmtree(short, ignore_errors=True)


@pytest.mark.slow
def test_a_two_node_cluster_gives_the_local_store_and_survives_a_node_kill(cluster, tmp_path):
    driver_dir = tmp_path / "driver"  # relative --out and --cache: only the driver sees them
    driver_dir.mkdir()
    args = [sys.executable, "-m", "soda_bench.cli", "reproduce", "--preset", "smoke"]
    args += ["--out", "results", "--cache", "cache", "--quiet", "--backend", "ray"]
    sets = {**TINY, "episodes": EPISODES, "checkpoint_every": 5}
    args += [f"--set={k}={v}" for k, v in sets.items() if k != "name"]
    env = {**cluster["env"], "RAY_ADDRESS": cluster["address"]}
    env["PYTHONPATH"] = str(Path(__file__).parent.parent)
    proc = subprocess.Popen(
        args, cwd=driver_dir, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    db = driver_dir / "results" / DB_NAME
    killed_at = None
    deadline = time.time() + 600
    while proc.poll() is None and time.time() < deadline:
        if killed_at is None:
            n = episodes_in(db)
            if n >= 30:
                pid = _raylet_of("node_b")
                assert pid is not None, "node B's raylet is not running"
                os.kill(pid, signal.SIGKILL)  # the node, and the tasks it ran, are gone
                killed_at = n
        time.sleep(0.1)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err[-3000:]
    assert killed_at is not None and killed_at < 4 * EPISODES, "the node died after the end"
    local = tmp_path / "local"
    cfg = tiny(episodes=EPISODES, checkpoint_every=5)
    reproduce(cfg, local, cache_dir=tmp_path / "local-cache", progress=False, outputs=False)
    assert rows(driver_dir / "results") == rows(local)
    assert check(driver_dir / "results").ok
    assert (driver_dir / "results" / "report.md").is_file()


def _driver(cwd, env, *sets):
    args = [sys.executable, "-m", "soda_bench.cli", "reproduce", "--preset", "smoke"]
    args += ["--out", "results", "--cache", "cache", "--quiet", "--backend", "ray", *sets]
    env = {**env, "PYTHONPATH": str(Path(__file__).parent.parent)}
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_the_cluster_refuses_a_driver_without_its_token_in_one_line_and_admits_ray_client(
    cluster, tmp_path
):
    no_token = {k: v for k, v in cluster["env"].items() if k != "RAY_AUTH_TOKEN_PATH"}
    wrong = tmp_path / "not_the_token"
    wrong.write_text("0" * 64)
    refused = {
        "no token": ({**no_token, "RAY_ADDRESS": cluster["address"]}, "has no token"),
        "wrong token": (
            {
                **cluster["env"],
                "RAY_AUTH_TOKEN_PATH": str(wrong),
                "RAY_ADDRESS": cluster["address"],
            },
            f"its token (RAY_AUTH_TOKEN_PATH={wrong}) is not the cluster's",
        ),
        "Ray Client, no token": ({**no_token, "RAY_ADDRESS": cluster["client"]}, "has no token"),
    }
    for name, (env, said) in refused.items():
        cwd = tmp_path / name.replace(" ", "_").replace(",", "")
        cwd.mkdir()
        t0 = time.perf_counter()
        done = _driver(cwd, env)
        assert done.returncode == 2, (name, done.stderr[-2000:])
        error = [line for line in done.stderr.splitlines() if line.startswith("soda-bench: error")]
        assert len(error) == 1 and said in error[0] and "ray get-auth-token" in error[0], name
        assert "Traceback" not in done.stderr, name
        assert not (cwd / "results").exists(), f"{name}: a results directory was made"
        assert time.perf_counter() - t0 < 60, name
    # The README's ray:// form, with the token: a run through Ray Client.
    cwd = tmp_path / "client"
    cwd.mkdir()
    sets = [f"--set={k}={v}" for k, v in {**TINY, "episodes": 10}.items() if k != "name"]
    done = _driver(cwd, {**cluster["env"], "RAY_ADDRESS": cluster["client"]}, *sets)
    assert done.returncode == 0, done.stderr[-3000:]
    assert check(cwd / "results").ok
