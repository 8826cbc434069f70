#!/usr/bin/env python3
"""motioncost from Python: upload CMU subject 16, build its motion graph,
then stream path-cost queries made from numpy arrays over one PathCost call.

    python3 -m pip install ./clients/python
    python3 clients/python/example.py --server 127.0.0.1:50051

Prints what the server answered and exits non-zero on any error or when an
answer makes no sense (ids out of order, the start itself unreachable, a
target off the map reachable, a path faster than the graph can move).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

try:
    import numpy as np

    import motioncost
except ImportError as e:
    sys.exit(f"error: {e.name} is missing: python3 -m pip install {Path(__file__).parent}")

HERE = Path(__file__).resolve().parent

SAMPLES = HERE.parents[1] / "samples" / "cmu-16"
# The paper's map, the server's default: 15.24 m square, 10 cells a side.
MAP_SIZE_M, MAP_CELLS = 15.24, 10


class CheckFailed(Exception):
    pass


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--server", default="127.0.0.1:50051", help="host:port")
    p.add_argument("--samples", type=Path, default=SAMPLES, help="CMU subject 16")
    p.add_argument("--class-name", default="python-example")
    p.add_argument("--behavior", default="run")
    p.add_argument("--queries", type=int, default=10_000)
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--timeout-s", type=float, default=600.0, help="per call")
    args = p.parse_args(argv)
    if args.queries < 16 or args.batch < 1:
        p.error("--queries must be at least 16 and --batch at least 1")
    host, sep, port = args.server.rpartition(":")
    if not sep or not host or not port.isdigit():
        p.error(f"--server must be host:port, not {args.server!r}")
    return args


def make_queries(n: int, seed: int):
    """Random world starts and targets; targets are drawn in the agent's
    frame (+x ahead, +y left) up to 1.5 map half-sides away, so some lie
    off the map. Queries 0-3 are fixed probes, and the last quarter repeats
    the first quarter's local targets from other world poses."""
    rng = np.random.default_rng(seed)
    start = np.column_stack(
        [rng.uniform(-100, 100, n), rng.uniform(-100, 100, n), rng.uniform(-np.pi, np.pi, n)]
    )
    local = rng.uniform(-1.5, 1.5, (n, 2)) * (MAP_SIZE_M / 2)
    local[:4] = [[0.0, 0.0], [1000.0, 0.0], [3.0, 0.0], [6.0, 0.0]]
    q = n // 4
    local[n - q :] = local[4 : 4 + q]
    cos, sin = np.cos(start[:, 2]), np.sin(start[:, 2])
    target = start[:, :2] + np.column_stack(
        [cos * local[:, 0] - sin * local[:, 1], sin * local[:, 0] + cos * local[:, 1]]
    )
    return start, target, local, q


def check(ok: bool, what: str):
    if not ok:
        raise CheckFailed(what)


def check_answers(seconds, reachable, local, repeats, top_speed):
    check(bool(reachable[0]) and 0 <= seconds[0] <= 0.5, f"the start is reachable at once ({seconds[0]:.3f} s)")
    check(not reachable[1], "a target 1 km away is unreachable")
    check(bool(reachable[2]) and seconds[2] > 0, f"3 m ahead is reachable ({seconds[2]:.3f} s)")
    check(not reachable[3] or seconds[3] > seconds[2], "6 m ahead takes longer than 3 m")
    cell = MAP_SIZE_M / MAP_CELLS
    off_map = np.abs(local).max(axis=1) > MAP_SIZE_M / 2 + cell
    check(not reachable[off_map].any(), f"none of {off_map.sum()} targets off the map is reachable")
    times = seconds[reachable]
    check(bool(np.isfinite(times).all() and (times >= 0).all()), "reachable times are finite, >= 0")
    dist = np.hypot(local[:, 0], local[:, 1])
    far = reachable & (dist > 2 * cell)
    speed = (dist[far] - cell * math.sqrt(2)) / seconds[far]
    check(bool((speed <= 1.5 * top_speed).all()), f"no path beats the top speed {top_speed:.2f} m/s")
    n, q = len(seconds), repeats
    same = (reachable[4 : 4 + q] == reachable[n - q :]) & (
        ~reachable[4 : 4 + q] | np.isclose(seconds[4 : 4 + q], seconds[n - q :], atol=1e-6)
    )
    check(same.mean() >= 0.99, f"a local target costs the same from any pose ({same.mean():.1%} of {q})")


def run(args) -> None:
    client = motioncost.Client(args.server, timeout_s=args.timeout_s)
    print(f"connected to {args.server}")
    # 16_35 carries its frame ranges in 16_35.amc.labels; 16_15 is all walk.
    asf, run_clip = client.upload(args.samples / "16.asf", args.samples / "16_35.amc")
    print(f"uploaded {asf.name}: skeleton {asf.id[:12]}, {asf.joints} joints, unit {asf.unit}")
    walk_clip = client.upload(args.samples / "16_15.amc", labels=["walk"])[0]
    for c in (run_clip, walk_clip):
        print(f"uploaded {c.name}: {c.frames} frames, {c.duration_s:.1f} s, height {c.height_m:.2f} m, labels {list(c.labels)} {c.label_ranges.split()}")
    cls = client.put_class(args.class_name, [run_clip, walk_clip])
    print(f"class {cls.name} version {cls.version} (built version {cls.built_version})")
    graph = client.build(cls.name, progress=print_progress)
    g = graph.graphs[0]
    behaviors = {b.name: b for b in g.behaviors}
    print(f"built {graph.class_name} v{graph.version}: {g.nodes} nodes, {g.edges} edges, "
          + ", ".join(f"{b.name} {b.seconds:.1f} s up to {b.top_speed_mps:.2f} m/s" for b in g.behaviors))
    check(args.behavior in behaviors, f"the graph has behavior {args.behavior!r}")

    start, target, local, repeats = make_queries(args.queries, args.seed)
    model = motioncost.Model(cls.name, args.behavior)
    began = time.perf_counter()
    seconds = client.path_cost(model, start, target, batch_size=args.batch)
    elapsed = time.perf_counter() - began
    reachable = ~np.isnan(seconds)
    check(len(seconds) == args.queries, f"{len(seconds)} answers to {args.queries} queries")
    times = seconds[reachable]
    check(times.size > 0, "some targets are reachable")
    n_batches = -(-args.queries // args.batch)
    print(f"path cost: {args.queries} queries in {n_batches} batches, {elapsed:.2f} s ({args.queries / elapsed:.0f}/s), "
          f"{reachable.sum()} reachable ({reachable.mean():.1%})")
    print(f"seconds to reach by {args.behavior}: min {times.min():.2f}, median {np.median(times):.2f}, "
          f"mean {times.mean():.2f}, max {times.max():.2f}")
    print(f"start itself {seconds[0]:.2f} s, 3 m ahead {seconds[2]:.2f} s, 6 m ahead "
          + (f"{seconds[3]:.2f} s" if reachable[3] else "unreachable") + (", 1 km away " + ("reachable!" if reachable[1] else "unreachable")))
    check_answers(seconds, reachable, local, repeats, behaviors[args.behavior].top_speed_mps)
    client.close()


_last_phase = {"phase": None, "step": -1}


def print_progress(phase: str, fraction: float) -> None:
    """One line per phase and per quarter of it."""
    step = min(4, int(fraction * 4 + 1e-9))
    if phase != _last_phase["phase"] or step > _last_phase["step"]:
        _last_phase.update(phase=phase, step=step)
        print(f"  build: {phase} {fraction:.0%}", flush=True)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        run(args)
    except CheckFailed as e:
        print(f"check failed: {e}", file=sys.stderr)
        return 1
    except motioncost.MotionCostError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print("checks passed: start ~0 s, off-map unreachable, speeds plausible, pose-invariant")
    return 0


if __name__ == "__main__":
    sys.exit(main())
