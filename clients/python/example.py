#!/usr/bin/env python3
"""motioncost from Python: upload CMU subject 16, build its motion graph,
then stream path-cost queries made from numpy arrays over one PathCost call.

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
    import grpc
    import numpy as np
except ImportError as e:
    sys.exit(f"error: {e.name} is missing: python3 -m pip install -r {Path(__file__).parent / 'requirements.txt'}")

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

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


def batches(pb, model, ids, start, target, size):
    for at in range(0, len(ids), size):
        yield pb.queries_pb2.PathCostBatch(
            queries=[
                pb.queries_pb2.PathCostQuery(
                    id=int(ids[i]),
                    model=model,
                    start=pb.common_pb2.Pose(x_m=s[0], y_m=s[1], heading_rad=s[2]),
                    target=pb.common_pb2.Point(x_m=t[0], y_m=t[1]),
                )
                for i, s, t in zip(range(at, at + size), start[at : at + size], target[at : at + size])
            ]
        )


def check(ok: bool, what: str):
    if not ok:
        raise CheckFailed(what)


def check_answers(ids, got_ids, seconds, reachable, local, repeats, top_speed):
    check(np.array_equal(ids, got_ids), "answer ids echo the query ids in order")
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
    n, q = len(ids), repeats
    same = (reachable[4 : 4 + q] == reachable[n - q :]) & (
        ~reachable[4 : 4 + q] | np.isclose(seconds[4 : 4 + q], seconds[n - q :], atol=1e-6)
    )
    check(same.mean() >= 0.99, f"a local target costs the same from any pose ({same.mean():.1%} of {q})")


def run(args) -> None:
    import motioncost_client as mc

    t = args.timeout_s
    channel, api = mc.connect(args.server)
    print(f"connected to {args.server}")
    asf = mc.upload(api.clips, args.samples / "16.asf", mc.clips_pb2.CLIP_FORMAT_ASF, timeout=t).clip
    print(f"uploaded {asf.name}: skeleton {asf.id[:12]}, {asf.joints} joints, unit {asf.unit}")
    ranges = (args.samples / "16_35.amc.labels").read_text()
    amc = mc.clips_pb2.CLIP_FORMAT_AMC
    run_clip = mc.upload(api.clips, args.samples / "16_35.amc", amc, skeleton_id=asf.id, label_ranges=ranges, timeout=t).clip
    walk_clip = mc.upload(api.clips, args.samples / "16_15.amc", amc, skeleton_id=asf.id, labels=["walk"], timeout=t).clip
    for c in (run_clip, walk_clip):
        print(f"uploaded {c.name}: {c.frames} frames, {c.duration_s:.1f} s, height {c.height_m:.2f} m, labels {list(c.labels)} {c.label_ranges.split()}")
    clips = [mc.graphs_pb2.ClassClip(clip_id=c.id) for c in (run_clip, walk_clip)]
    cls = api.graphs.PutClass(mc.graphs_pb2.PutClassRequest(**{"class": mc.graphs_pb2.AgentClass(name=args.class_name, clips=clips)}), timeout=t)
    print(f"class {cls.name} version {cls.version} (built version {cls.built_version})")
    graph = None
    for event in api.graphs.BuildGraph(mc.graphs_pb2.BuildGraphRequest(class_name=cls.name), timeout=t):
        if event.HasField("progress"):
            print_progress(event.progress)
        else:
            graph = event.graph
    check(graph is not None, "the build ends with the graph")
    g = graph.graphs[0]
    behaviors = {b.name: b for b in g.behaviors}
    print(f"built {graph.class_name} v{graph.version}: {g.nodes} nodes, {g.edges} edges, "
          + ", ".join(f"{b.name} {b.seconds:.1f} s up to {b.top_speed_mps:.2f} m/s" for b in g.behaviors))
    check(args.behavior in behaviors, f"the graph has behavior {args.behavior!r}")

    start, target, local, repeats = make_queries(args.queries, args.seed)
    ids = np.arange(1, args.queries + 1, dtype=np.uint64)
    model = mc.common_pb2.ModelRef(class_name=cls.name, behavior=args.behavior)
    began = time.perf_counter()
    answers = [a for out in api.queries.PathCost(batches(mc, model, ids, start, target, args.batch), timeout=t) for a in out.answers]
    elapsed = time.perf_counter() - began
    got_ids = np.array([a.id for a in answers], dtype=np.uint64)
    seconds = np.array([a.seconds for a in answers])
    reachable = np.array([a.reachable for a in answers], dtype=bool)
    check(len(answers) == args.queries, f"{len(answers)} answers to {args.queries} queries")
    times = seconds[reachable]
    check(times.size > 0, "some targets are reachable")
    n_batches = -(-args.queries // args.batch)
    print(f"path cost: {args.queries} queries in {n_batches} batches, {elapsed:.2f} s ({args.queries / elapsed:.0f}/s), "
          f"{reachable.sum()} reachable ({reachable.mean():.1%})")
    print(f"seconds to reach by {args.behavior}: min {times.min():.2f}, median {np.median(times):.2f}, "
          f"mean {times.mean():.2f}, max {times.max():.2f}")
    print(f"start itself {seconds[0]:.2f} s, 3 m ahead {seconds[2]:.2f} s, 6 m ahead "
          + (f"{seconds[3]:.2f} s" if reachable[3] else "unreachable") + (", 1 km away " + ("reachable!" if reachable[1] else "unreachable")))
    check_answers(ids, got_ids, seconds, reachable, local, repeats, behaviors[args.behavior].top_speed_mps)
    channel.close()


_last_phase = {"phase": None, "step": -1}


def print_progress(progress) -> None:
    """One line per phase and per quarter of it."""
    step = min(4, int(progress.fraction * 4 + 1e-9))
    if progress.phase != _last_phase["phase"] or step > _last_phase["step"]:
        _last_phase.update(phase=progress.phase, step=step)
        print(f"  build: {progress.phase} {progress.fraction:.0%}", flush=True)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        run(args)
    except CheckFailed as e:
        print(f"check failed: {e}", file=sys.stderr)
        return 1
    except grpc.FutureTimeoutError:
        print(f"error: no server answers at {args.server}", file=sys.stderr)
        return 1
    except Exception as e:  # grpc.RpcError, a timeout, a missing package
        code = getattr(e, "code", None)
        if callable(code):
            print(f"error: {code().name}: {e.details()}", file=sys.stderr)
        else:
            print(f"error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print("checks passed: ids in order, start ~0 s, off-map unreachable, speeds plausible, pose-invariant")
    return 0


if __name__ == "__main__":
    sys.exit(main())
