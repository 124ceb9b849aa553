"""A driver that cannot join Ray says so in one line, in bounded time, before a results
directory exists: a bad RAY_AUTH_MODE, an address that is not one, one where nothing answers,
'auto' with no cluster. (Refusals by a running cluster, no token and a wrong one, are in
tests/test_cluster.py: they need a cluster, which is slow to start.)"""

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("ray")


def _closed_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # nothing listens once the socket is closed


CASES = {
    "bad auth mode": ({"RAY_AUTH_MODE": "bogus"}, "RAY_AUTH_MODE='bogus' is not allowed"),
    "not an address": ({"RAY_ADDRESS": "notahost:::"}, "is not an address"),
    "port not a number": ({"RAY_ADDRESS": "head:６３７９"}, "is not an address"),
    "nothing answers": (
        {"RAY_ADDRESS": f"127.0.0.1:{_closed_port()}"},
        "no Ray cluster answers at RAY_ADDRESS",
    ),
    "auto, no cluster and no token": (
        {"RAY_ADDRESS": "auto"},
        "start one with `ray start --head`",  # whether Ray asks for the token first or not
    ),
}


@pytest.mark.parametrize("name", CASES)
def test_a_driver_that_cannot_join_ray_gets_one_line_and_no_results_directory(name, tmp_path):
    extra, said = CASES[name]
    home = tmp_path / "home"  # no ~/.ray/auth_token
    home.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(HOME=str(home), PYTHONPATH=str(Path(__file__).parent.parent), **extra)
    args = [sys.executable, "-m", "soda_bench.cli", "reproduce", "--preset", "smoke"]
    args += ["--out", "results", "--quiet", "--backend", "ray"]
    t0 = time.perf_counter()
    done = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert time.perf_counter() - t0 < 60
    assert done.returncode == 2, done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    errors = [line for line in done.stderr.splitlines() if line.startswith("soda-bench: error")]
    assert len(errors) == 1 and said in errors[0], done.stderr[-2000:]
    assert "docs/cluster.md" in errors[0]
    assert not (tmp_path / "results").exists()
