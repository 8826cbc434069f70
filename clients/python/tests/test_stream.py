"""`path_cost_stream`: one PathCost call across many steps, answering as
`path_cost` does."""

from __future__ import annotations

import numpy as np
import pytest

import motioncost


def path_cost_calls(server) -> float:
    return server.metric("grpc_server_started_total", grpc_method="PathCost")


def test_one_stream_serves_every_step(server):
    rng = np.random.default_rng(3)
    with motioncost.Client(server.addr) as client:
        before = path_cost_calls(server)
        answers = []
        steps = []
        with client.path_cost_stream("soldier:run") as pc:
            for step in range(200):
                n = int(rng.integers(1, 100))
                starts = np.column_stack([rng.uniform(-5, 5, (n, 2)), rng.uniform(-3, 3, n)])
                targets = starts[:, :2] + rng.uniform(-6, 6, (n, 2))
                steps.append((starts, targets))
                answers.append(pc(starts, targets))
            # Another model on the same stream, for one batch.
            walk = pc(*steps[0], model="soldier:walk")
        assert path_cost_calls(server) == before + 1, "200 steps, one PathCost call"
        for (starts, targets), got in zip(steps, answers):
            np.testing.assert_array_equal(got, client.path_cost("soldier:run", starts, targets))
        np.testing.assert_array_equal(walk, client.path_cost("soldier:walk", *steps[0]))
        reached = np.concatenate(answers)
        assert 0 < np.isnan(reached).sum() < len(reached)


def test_a_step_larger_than_a_batch_and_an_empty_one(server):
    rng = np.random.default_rng(4)
    starts = np.column_stack([rng.uniform(-5, 5, (10_000, 2)), rng.uniform(-3, 3, 10_000)])
    targets = starts[:, :2] + rng.uniform(-6, 6, (10_000, 2))
    with motioncost.Client(server.addr) as client:
        with client.path_cost_stream("soldier:run", cells=12, size_m=18.0) as pc:
            big = pc(starts, targets)
            assert pc(np.zeros((0, 3)), np.zeros((0, 2))).shape == (0,)
            again = pc(starts[:10], targets[:10])
        np.testing.assert_array_equal(big, client.path_cost("soldier:run", starts, targets, cells=12, size_m=18.0))
        np.testing.assert_array_equal(again, big[:10])


def test_an_error_ends_the_stream_with_the_field(server):
    with motioncost.Client(server.addr) as client:
        with client.path_cost_stream("soldier:swim") as pc:
            with pytest.raises(motioncost.MotionCostError) as e:
                pc(np.zeros((2, 3)), np.ones((2, 2)))
            assert (e.value.code.name, e.value.field) == ("INVALID_ARGUMENT", "columns.model.behavior")
            with pytest.raises(RuntimeError, match="closed"):
                pc(np.zeros((2, 3)), np.ones((2, 2)))
        with client.path_cost_stream("soldier:run") as pc:
            with pytest.raises(ValueError, match=r"targets\[1, 0\]"):
                pc(np.zeros((2, 3)), np.array([[0.0, 0.0], [np.inf, 0.0]]))
            assert not np.isnan(pc(np.zeros((1, 3)), np.ones((1, 2)))[0]), "a refused step leaves the stream open"
