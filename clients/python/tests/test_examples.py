"""The pursuit-evasion loop and the benchmark run, briefly, and say what
they should."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]


def run(script: str, *args: str) -> str:
    out = subprocess.run([sys.executable, str(HERE / script), *args], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout


def test_pursuit_policy_outlasts_random_spots(server):
    def capture_time(*extra: str) -> float:
        out = run("examples/pursuit.py", "--server", server.addr, "--steps", "100", *extra)
        assert re.search(r"100 steps of 16 arenas \(384 path costs a step\) in [\d.]+ s: [\d,]+ steps/s", out), out
        return float(re.search(r"mean time to capture ([\d.]+) s", out).group(1))

    assert capture_time() > 1.5 * capture_time("--random")


def test_benchmark_prints_its_figures(server):
    out = run("bench/stream.py", "--server", server.addr, "--rounds", "50", "--queries", "20000", "--repeat", "1")
    assert re.search(r"^path_cost_stream, 64 queries, 50 round trips: p50 [\d.]+ ms, p99 [\d.]+ ms", out, re.M), out
    assert re.search(r"^aio path_cost_stream, 64 queries", out, re.M), out
    assert re.search(r"^path_cost, 20000 queries in batches of 4096: [\d,]+ answers/s", out, re.M), out
    assert re.search(r"^aio path_cost \(a batch once the last is answered\), 20000 queries: [\d,]+ answers/s", out, re.M), out
    assert re.search(r"^rows \(a message per query\), 2000 queries", out, re.M), out
