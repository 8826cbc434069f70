#!/usr/bin/env python3
"""Benchmarks of the Python client against a running server (printed, not
timed tests):

- `path_cost_stream` round trip for 64 queries: p50 and p99 over
  `--rounds` steps on one open stream (blocking and asyncio clients);
- `path_cost` throughput: `--queries` (1M) queries in batches of 4096 over
  one call, answers/s (blocking, then asyncio);
- the same queries as rows (one PathCostQuery message each, the form
  before columns) for comparison, on a tenth of them.

    cargo run --release -- serve &
    python3 clients/python/bench/stream.py --server 127.0.0.1:50051

A stream takes at most the server's --stream-batches-per-s (2000) a
second beyond a one-second burst; `--rounds` stays inside the burst.
"""

from __future__ import annotations

import argparse
import asyncio
import time

import numpy as np

import motioncost
import motioncost.aio
from motioncost.v1 import common_pb2, queries_pb2


def queries(n: int, seed: int):
    rng = np.random.default_rng(seed)
    starts = np.column_stack([rng.uniform(-50, 50, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    return starts, starts[:, :2] + rng.uniform(-8, 8, (n, 2))


def percentiles(seconds: list[float]) -> str:
    ms = np.array(seconds) * 1e3
    return f"p50 {np.percentile(ms, 50):.3f} ms, p99 {np.percentile(ms, 99):.3f} ms, max {ms.max():.3f} ms"


def stream_round_trips(client: motioncost.Client, model: str, rounds: int) -> list[float]:
    starts, targets = queries(64, seed=1)
    times = []
    with client.path_cost_stream(model) as pc:
        for _ in range(50):  # warm-up: the map into the cache, the connection up
            pc(starts, targets)
        for _ in range(rounds):
            began = time.perf_counter()
            pc(starts, targets)
            times.append(time.perf_counter() - began)
    return times


async def aio_round_trips(server: str, model: str, rounds: int) -> list[float]:
    starts, targets = queries(64, seed=1)
    times = []
    async with motioncost.aio.Client(server) as client:
        async with client.path_cost_stream(model) as pc:
            for _ in range(50):
                await pc(starts, targets)
            for _ in range(rounds):
                began = time.perf_counter()
                await pc(starts, targets)
                times.append(time.perf_counter() - began)
    return times


async def aio_answers_per_s(server: str, token, model: str, starts, targets, batch: int) -> float:
    async with motioncost.aio.Client(server, token=token, timeout_s=600) as client:
        began = time.perf_counter()
        seconds = await client.path_cost(model, starts, targets, batch_size=batch)
        return len(seconds) / (time.perf_counter() - began)


def rows_answers_per_s(client: motioncost.Client, model: str, starts, targets, batch: int) -> float:
    """The row form, through the generated stub: a message per query."""
    m = motioncost.Model.parse(model).to_pb()

    def batches():
        for at in range(0, len(starts), batch):
            yield queries_pb2.PathCostBatch(
                queries=[
                    queries_pb2.PathCostQuery(
                        id=at + i,
                        model=m,
                        start=common_pb2.Pose(x_m=s[0], y_m=s[1], heading_rad=s[2]),
                        target=common_pb2.Point(x_m=t[0], y_m=t[1]),
                    )
                    for i, (s, t) in enumerate(zip(starts[at : at + batch], targets[at : at + batch]))
                ]
            )

    began = time.perf_counter()
    answers = 0
    for out in client.stubs.queries.PathCost(batches(), metadata=client.metadata):
        seconds = np.array([a.seconds for a in out.answers])
        reachable = np.array([a.reachable for a in out.answers])
        seconds[~reachable] = np.nan
        answers += len(seconds)
    assert answers == len(starts)
    return answers / (time.perf_counter() - began)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--server", default="127.0.0.1:50051", help="host:port")
    p.add_argument("--token", default=None)
    p.add_argument("--model", default="soldier:run")
    p.add_argument("--rounds", type=int, default=1000)
    p.add_argument("--queries", type=int, default=1_000_000)
    p.add_argument("--batch", type=int, default=4096)
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()

    with motioncost.Client(args.server, token=args.token, timeout_s=600) as client:
        times = stream_round_trips(client, args.model, args.rounds)
        print(f"path_cost_stream, 64 queries, {args.rounds} round trips: {percentiles(times)}")
        times = asyncio.run(aio_round_trips(args.server, args.model, args.rounds))
        print(f"aio path_cost_stream, 64 queries, {args.rounds} round trips: {percentiles(times)}")

        starts, targets = queries(args.queries, seed=2)
        rates = []
        for _ in range(args.repeat):
            began = time.perf_counter()
            seconds = client.path_cost(args.model, starts, targets, batch_size=args.batch)
            rates.append(len(seconds) / (time.perf_counter() - began))
        print(
            f"path_cost, {args.queries} queries in batches of {args.batch}: "
            + ", ".join(f"{r:,.0f}" for r in rates)
            + f" answers/s (best {max(rates):,.0f}); {np.isnan(seconds).mean():.0%} unreachable"
        )
        rate = asyncio.run(aio_answers_per_s(args.server, args.token, args.model, starts, targets, args.batch))
        print(f"aio path_cost (a batch once the last is answered), {args.queries} queries: {rate:,.0f} answers/s")
        n = max(1, args.queries // 10)
        rows = rows_answers_per_s(client, args.model, starts[:n], targets[:n], args.batch)
        print(f"rows (a message per query), {n} queries in batches of {args.batch}: {rows:,.0f} answers/s")


if __name__ == "__main__":
    main()
