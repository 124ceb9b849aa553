"""The runner on a real multi-node Ray cluster, on this machine: a head and a second node
(``ray start``, each with its own temp dir and resources), the driver in a directory no
worker can see, and node loss mid-run. Slow: a cluster takes a while to start."""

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


@pytest.fixture
def cluster(tmp_path):
    pytest.importorskip("ray")
    import ray

    ray.shutdown()  # no instance of this process's own in the way
    # Ray's sockets live under its temp dir, and a Unix socket path has at most 107 bytes.
    short = Path(tempfile.mkdtemp(prefix="sb-ray-", dir="/tmp"))
    port = _free_port()
    address = f"127.0.0.1:{port}"
    common = ["--num-cpus=1", "--disable-usage-stats"]
    head = [str(RAY), "start", "--head", f"--port={port}", "--include-dashboard=false"]
    head += [f"--temp-dir={short / 'head'}", '--resources={"head": 1}', *common]
    node = [str(RAY), "start", f"--address={address}", f"--temp-dir={short / 'node'}"]
    node += ['--resources={"node_b": 1}', *common]
    try:
        for cmd in (head, node):
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
            assert done.returncode == 0, done.stderr[-2000:]
        yield address
    finally:
        subprocess.run([str(RAY), "stop", "--force"], capture_output=True, timeout=120)
        shutil.rmtree(short, ignore_errors=True)


@pytest.mark.slow
def test_a_two_node_cluster_gives_the_local_store_and_survives_a_node_kill(cluster, tmp_path):
    driver_dir = tmp_path / "driver"  # relative --out and --cache: only the driver sees them
    driver_dir.mkdir()
    args = [sys.executable, "-m", "soda_bench.cli", "reproduce", "--preset", "smoke"]
    args += ["--out", "results", "--cache", "cache", "--quiet", "--backend", "ray"]
    sets = {**TINY, "episodes": EPISODES, "checkpoint_every": 5}
    args += [f"--set={k}={v}" for k, v in sets.items() if k != "name"]
    env = {**os.environ, "RAY_ADDRESS": cluster}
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
