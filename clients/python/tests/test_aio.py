"""`motioncost.aio.Client`: the same calls and answers on asyncio."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

import motioncost
import motioncost.aio


def queries(n: int, seed: int):
    rng = np.random.default_rng(seed)
    starts = np.column_stack([rng.uniform(-5, 5, (n, 2)), rng.uniform(-3, 3, n)])
    return starts, starts[:, :2] + rng.uniform(-6, 6, (n, 2))


def test_asyncio_answers_as_the_blocking_client(server):
    starts, targets = queries(5000, seed=5)
    with motioncost.Client(server.addr) as blocking:
        expected = blocking.path_cost("soldier:run", starts, targets)
        expected_map = blocking.cost_map("soldier:run")
        expected_select = blocking.select("soldier", (0, 0, 0), (5, 0), ["walk", "run"], algorithm="grassfire")

    async def main():
        async with motioncost.aio.Client(server.addr) as client:
            # Several calls at once on one channel.
            together = await asyncio.gather(
                *(client.path_cost("soldier:run", starts, targets, batch_size=1000) for _ in range(4))
            )
            async with client.path_cost_stream("soldier:run") as pc:
                steps = [await pc(starts[i : i + 64], targets[i : i + 64]) for i in range(0, 640, 64)]
            m = await client.cost_map("soldier:run")
            s = await client.select("soldier", (0, 0, 0), (5, 0), ["walk", "run"], algorithm="grassfire")
            r = await client.reach_first(
                ("soldier:run", (0, 0, 0)), [("soldier/wounded:walk", (4, 1.5, 3.14))], algorithm="grassfire"
            )
            with pytest.raises(motioncost.MotionCostError) as e:
                await client.path_cost("soldier:fly", starts[:1], targets[:1])
            return together, steps, m, s, r, e.value

    together, steps, m, s, r, error = asyncio.run(main())
    for got in together:
        np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(np.concatenate(steps), expected[:640])
    np.testing.assert_array_equal(m.seconds, expected_map.seconds)
    assert s == expected_select
    assert r.best is not None
    assert (error.code.name, error.field) == ("INVALID_ARGUMENT", "columns.model.behavior")


def test_asyncio_stream_error_and_reuse(server):
    async def main():
        async with motioncost.aio.Client(server.addr) as client:
            before = server.metric("grpc_server_started_total", grpc_method="PathCost")
            async with client.path_cost_stream("soldier:run") as pc:
                for _ in range(100):
                    await pc(*queries(32, seed=6))
            after = server.metric("grpc_server_started_total", grpc_method="PathCost")
            async with client.path_cost_stream("nobody:run") as pc:
                with pytest.raises(motioncost.MotionCostError) as e:
                    await pc(*queries(4, seed=7))
                with pytest.raises(RuntimeError, match="closed"):
                    await pc(*queries(4, seed=7))
            return after - before, e.value

    calls, error = asyncio.run(main())
    assert calls == 1
    assert error.code.name == "NOT_FOUND"
