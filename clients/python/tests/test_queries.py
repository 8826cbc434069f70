"""Path cost, cost maps, reach first and select against a live server,
checked against the CLI, against each other and against the geometry."""

from __future__ import annotations

import csv
import math
import subprocess

import numpy as np
import pytest

import motioncost
from conftest import binary


@pytest.fixture(scope="module")
def client(server):
    with motioncost.Client(server.addr) as c:
        yield c


def random_queries(n: int, seed: int):
    """Starts anywhere (integer-degree headings, so the CLI's degrees are
    exact), targets within 10 m: some reachable, some not, some off the map."""
    rng = np.random.default_rng(seed)
    starts = np.column_stack(
        [rng.uniform(-40, 40, n), rng.uniform(-40, 40, n), np.radians(rng.integers(-180, 180, n))]
    )
    targets = starts[:, :2] + rng.uniform(-10, 10, (n, 2))
    return starts, targets


def test_path_cost_equals_the_cli(client, server, tmp_path):
    starts, targets = random_queries(2000, seed=1)
    ours = client.path_cost("soldier:run", starts, targets)
    queries = tmp_path / "queries.csv"
    with queries.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["id", "x", "y", "heading_deg", "tx", "ty"])
        for i, (s, t) in enumerate(zip(starts, targets)):
            w.writerow([i, *(repr(float(v)) for v in (s[0], s[1], np.degrees(s[2]), t[0], t[1]))])
    out = tmp_path / "answers.csv"
    subprocess.run(
        [str(binary()), "client", "--server", f"http://{server.addr}", "path-cost", "soldier",
         "--behavior", "run", "--queries", str(queries), "--out", str(out)],
        check=True, capture_output=True, text=True,
    )
    rows = list(csv.DictReader(out.open()))
    assert [int(r["id"]) for r in rows] == list(range(2000))
    cli = np.array([float(r["seconds"]) if r["seconds"] else np.nan for r in rows])
    assert np.array_equal(np.isnan(ours), np.isnan(cli)), "the same queries are unreachable"
    reached = ~np.isnan(ours)
    assert 200 < reached.sum() < 1900, f"{reached.sum()} of 2000 reachable"
    # The CLI prints 4 decimals.
    np.testing.assert_allclose(ours[reached], cli[reached], rtol=0, atol=5e-5)


def test_unreachable_is_nan_and_the_start_is_free(client):
    starts = np.zeros((4, 3))
    targets = np.array([[0.0, 0.0], [3.0, 0.0], [1000.0, 0.0], [0.0, -1000.0]])
    seconds = client.path_cost("soldier:run", starts, targets)
    assert seconds.dtype == np.float64 and seconds.shape == (4,)
    assert 0.0 <= seconds[0] <= 0.5
    assert 0.3 < seconds[1] < 3.0
    assert np.isnan(seconds[2]) and np.isnan(seconds[3])


def test_one_start_for_many_targets_and_batches_of_any_size(client):
    starts, targets = random_queries(1000, seed=2)
    whole = client.path_cost("soldier:walk", starts, targets)
    small = client.path_cost("soldier:walk", starts, targets, batch_size=7)
    np.testing.assert_array_equal(whole, small)
    one = client.path_cost("soldier:walk", starts[5], targets[:50])
    np.testing.assert_array_equal(one, client.path_cost("soldier:walk", np.tile(starts[5], (50, 1)), targets[:50]))
    assert client.path_cost("soldier:walk", np.zeros((0, 3)), np.zeros((0, 2))).shape == (0,)


def test_models_as_strings_and_objects(client):
    starts = np.zeros((3, 3))
    targets = np.array([[2.0, 0.0], [4.0, 0.0], [5.0, 1.0]])
    run = client.path_cost(motioncost.Model("soldier", "run"), starts, targets)
    np.testing.assert_array_equal(run, client.path_cost("soldier:run", starts, targets))
    wounded = client.path_cost("soldier/wounded:walk", starts, targets)
    np.testing.assert_array_equal(wounded, client.path_cost(motioncost.Model("soldier", "walk", "wounded"), starts, targets))
    # The wounded variant walks at most 1.6 m/s: slower than a run.
    assert (wounded > run).all(), (wounded, run)
    assert motioncost.Model.parse("soldier/wounded:walk") == motioncost.Model("soldier", "walk", "wounded")
    assert str(motioncost.Model("soldier", "walk", "wounded")) == "soldier/wounded:walk"
    for bad in ["soldier", ":run", "soldier:", "soldier/:run"]:
        with pytest.raises(ValueError):
            motioncost.Model.parse(bad)


def test_map_options_as_keywords_or_an_object(client):
    starts = np.zeros((2, 3))
    targets = np.array([[9.0, 0.0], [3.0, 0.0]])
    paper = client.path_cost("soldier:run", starts, targets)
    assert np.isnan(paper[0]), "9 m is off the paper's 15.24 m map"
    bigger = client.path_cost("soldier:run", starts, targets, size_m=24.0, cells=16)
    assert not np.isnan(bigger[0])
    options = motioncost.MapOptions(size_m=24.0, cells=16)
    np.testing.assert_array_equal(bigger, client.path_cost("soldier:run", starts, targets, options=options))
    grassfire = client.path_cost("soldier:run", starts, targets, options=options, algorithm="grassfire")
    assert not np.array_equal(grassfire, bigger)
    # Current motion conditions the map; a speed no frame shows is refused.
    moving = client.path_cost("soldier:run", starts, targets, speed=3.0)
    assert np.isnan(moving[0]) and not np.isnan(moving[1])
    with pytest.raises(motioncost.MotionCostError) as e:
        client.path_cost("soldier:run", starts, targets, speed=20.0)
    assert e.value.code.name == "INVALID_ARGUMENT" and "20.00" in e.value.message


def test_bad_arrays_and_options_are_refused_before_sending(client):
    with pytest.raises(ValueError, match=r"starts: expected shape \(N, 3\)"):
        client.path_cost("soldier:run", np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"targets: expected shape \(N, 2\)"):
        client.path_cost("soldier:run", np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="3 rows and targets 4"):
        client.path_cost("soldier:run", np.zeros((3, 3)), np.zeros((4, 2)))
    starts = np.zeros((5, 3))
    starts[3, 2] = np.nan
    with pytest.raises(ValueError, match=r"starts\[3, 2\] \(heading_rad\) is nan"):
        client.path_cost("soldier:run", starts, np.zeros((5, 2)))
    with pytest.raises(ValueError, match="cells 0"):
        client.path_cost("soldier:run", np.zeros((1, 3)), np.zeros((1, 2)), cells=0)
    with pytest.raises(ValueError, match="algorithm"):
        client.path_cost("soldier:run", np.zeros((1, 3)), np.zeros((1, 2)), algorithm="astar")
    with pytest.raises(TypeError, match="unknown map option size"):
        client.path_cost("soldier:run", np.zeros((1, 3)), np.zeros((1, 2)), size=3)


def test_server_errors_carry_code_message_and_field(client):
    one = (np.zeros((1, 3)), np.ones((1, 2)))
    with pytest.raises(motioncost.MotionCostError) as e:
        client.path_cost("soldier:fly", *one)
    assert e.value.code.name == "INVALID_ARGUMENT"
    assert e.value.field == "columns.model.behavior"
    assert "fly" in e.value.message and "run" in e.value.message
    with pytest.raises(motioncost.MotionCostError) as e:
        client.path_cost("soldier:run", *one, heading_bins=0)
    assert (e.value.code.name, e.value.field) == ("INVALID_ARGUMENT", "options.exact.heading_bins")
    with pytest.raises(motioncost.MotionCostError) as e:
        client.path_cost("nobody:run", *one)
    assert e.value.code.name == "NOT_FOUND" and e.value.field is None
    assert "nobody" in str(e.value)
    with pytest.raises(motioncost.MotionCostError) as e:
        client.path_cost("soldier:run", *one, world="no-such-world")
    assert e.value.code.name == "NOT_FOUND"


def test_cost_map_matches_path_cost_at_every_cell(client):
    phases = []
    m = client.cost_map("soldier:run", progress=lambda phase, fraction: phases.append((phase, fraction)))
    assert m.seconds.shape == (10, 10) and m.seconds.dtype == np.float64
    assert m.origin == (5, 5) and math.isclose(m.cell_size_m, 1.524)
    assert m.seconds[m.origin[1], m.origin[0]] <= 0.5
    reached = ~np.isnan(m.seconds)
    assert reached.sum() > 10
    x, y = m.local_xy()
    cells = np.column_stack([x.ravel(), y.ravel()])
    seconds = client.path_cost("soldier:run", np.zeros(3), cells)
    np.testing.assert_allclose(seconds, m.seconds.ravel(), rtol=1e-6, equal_nan=True)
    again = client.cost_map("soldier:run")
    assert again.cached and again.cache_key == m.cache_key
    assert client.cost_map("soldier:run", png=True).png.startswith(b"\x89PNG")


def test_reach_first_and_select(client):
    # Small constant-speed maps, quick to compute: each opponent's grid
    # grows to cover the agent's, and the exact search's are the ones
    # the other tests check.
    small = motioncost.MapOptions(size_m=9.0, cells=6, algorithm="grassfire")
    me = motioncost.Actor("soldier:run", (0.0, 0.0, 0.0))
    slow = ("soldier/wounded:walk", (4.0, 1.5, math.pi))
    r = client.reach_first(me, [slow], target=(4.0, 0.0), action_time=0.2, options=small)
    assert r.best is not None and len(r) > 0
    assert r.best.score == r.score.max()
    assert (r.margin_s[~np.isnan(r.margin_s)] >= 0).all(), "every qualifying cell is won"
    noisy = client.reach_first(me, [slow], sigma=0.5, options=small)
    assert len(noisy) > 0 and ((noisy.p_first >= 0) & (noisy.p_first <= 1)).all()
    assert noisy.best.p_first == pytest.approx(noisy.p_first[0])
    # A faster opponent right beside the agent wins more cells.
    fast = ("soldier:run", (0.5, 0.0, 0.0))
    beside = client.reach_first(me, [fast], options=small)
    assert len(beside) < len(client.reach_first(me, [slow], options=small))

    # A reserve goes with a speed (the server reads it from the motion),
    # for the agent and for the options alike; out of [0, 1] it is refused.
    with pytest.raises(ValueError, match="reserve needs speed"):
        client.reach_first(motioncost.Actor("soldier:run", reserve=0.5), [slow], options=small)
    with pytest.raises(ValueError, match="needs speed"):
        client.select("soldier", (0.0, 0.0, 0.0), (6.0, 0.0), ["run"], options=small, reserve=0.5)
    tired = motioncost.Actor("soldier:run", speed=3.0, speed_tol=5.0, reserve=2.0)
    with pytest.raises(motioncost.MotionCostError) as e:
        client.reach_first(tired, [slow], options=small)
    assert e.value.field == "agent.current.reserve_fraction"
    s = client.select("soldier", (0.0, 0.0, 0.0), (6.0, 0.0), ["walk", "run"], options=small)
    assert s.best == "run" and s.seconds["run"] < s.seconds["walk"]
    with pytest.raises(motioncost.MotionCostError) as e:
        client.select("soldier/wounded", (0.0, 0.0, 0.0), (6.0, 0.0), ["walk", "run"], options=small)
    assert e.value.code.name == "FAILED_PRECONDITION" and "run" in e.value.message, "wounded cannot run"


def test_path_cost_in_a_stored_world(client):
    from motioncost.v1 import common_pb2, worlds_pb2

    wall = common_pb2.Polygon(vertices=[common_pb2.Point(x_m=x, y_m=y) for x, y in [(2, -4), (2.5, -4), (2.5, 4), (2, 4)]])
    stored = client.stubs.worlds.PutWorld(
        worlds_pb2.PutWorldRequest(name="py-wall", content=worlds_pb2.WorldContent(obstacles=[wall])),
        metadata=client.metadata,
    )
    starts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
    targets = np.array([[4.0, 0.0], [-1.5, 0.0], [7.0, 0.0]])
    open_ground = client.path_cost("soldier:run", starts, targets)
    walled = client.path_cost("soldier:run", starts, targets, world=f"py-wall@{stored.version}")
    assert not np.isnan(open_ground).any()
    assert np.isnan(walled[0]) or walled[0] > open_ground[0] + 0.2, "the wall is in the way"
    assert walled[2] == pytest.approx(open_ground[2], abs=0.1), "beyond the wall, nothing is in the way"
    with pytest.raises(ValueError, match="NAME"):
        client.path_cost("soldier:run", starts, targets, world="py-wall@0")
