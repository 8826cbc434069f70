"""Uploading capture, defining a class and building its graph from Python,
then asking the new class."""

from __future__ import annotations

import numpy as np
import pytest

import motioncost
from conftest import SAMPLES


def test_upload_put_class_build_then_query(server):
    cmu = SAMPLES / "cmu-16"
    with motioncost.Client(server.addr, timeout_s=300) as client:
        run, walk = client.upload(cmu / "16_35.amc", cmu / "16_15.amc")
        assert run.skeleton_id and run.skeleton_id == walk.skeleton_id, "16.asf found beside them, sent once"
        assert "run" in run.label_ranges, "the .labels sidecar went along"
        again = client.upload(cmu / "16_15.amc", labels=["walk"])[0]
        assert "walk" in again.labels
        cls = client.put_class("py-test", [run, (again, ["walk"])], variants={"slow": ["no-run", "max-speed=1.6"]})
        assert cls.name == "py-test" and cls.version >= 1
        progress = []
        graph = client.build("py-test", progress=lambda phase, fraction: progress.append((phase, fraction)))
        assert progress and all(0.0 <= f <= 1.0 for _, f in progress)
        assert {b.name for b in graph.graphs[0].behaviors} >= {"run", "walk"}
        assert [g.variant for g in graph.graphs] == ["", "slow"]
        assert client.graph("py-test").version == graph.version
        mirrored = client.put_class("py-mirror", [run, (again, ["walk"])], mirror=True)
        assert mirrored.build.mirror and not cls.build.mirror
        tired = client.put_class("py-tired", [run], endurance="soldier")
        assert (tired.build.endurance.critical_speed_mps, tired.build.endurance.reserve_m) == (3.5, 150.0)
        assert not tired.build.endurance.HasField("recovery_tau_s") and not cls.build.HasField("endurance")
        own = {"critical_speed_mps": 2.0, "reserve_m": 40.0, "recovery_tau_s": 30.0}
        assert client.put_class("py-tired", [run], endurance=own).build.endurance.recovery_tau_s == 30.0
        with pytest.raises(ValueError, match="no such preset"):
            client.put_class("py-tired", [run], endurance="marathoner")
        with pytest.raises(ValueError, match="missing reserve_m"):
            client.put_class("py-tired", [run], endurance={"critical_speed_mps": 2.0})
        with pytest.raises(motioncost.MotionCostError) as e:
            client.put_class("py-tired", [run], endurance={**own, "reserve_m": 0.0})
        assert (e.value.code.name, e.value.field) == ("INVALID_ARGUMENT", "class.build.endurance.reserve_m")

        starts, targets = np.zeros((2, 3)), np.array([[3.0, 0.0], [1e3, 0.0]])
        run_s = client.path_cost("py-test:run", starts, targets)
        assert 0 < run_s[0] < 3 and np.isnan(run_s[1])
        # A variant only takes edges away: nowhere is it faster.
        walk = client.cost_map("py-test:walk").seconds
        slow = client.cost_map("py-test/slow:walk").seconds
        assert np.isnan(walk).sum() <= np.isnan(slow).sum() < walk.size
        both = ~np.isnan(slow)
        assert (slow[both] >= walk[both] - 1e-6).all()
        with pytest.raises(motioncost.MotionCostError) as e:
            client.path_cost("py-test/slow:run", starts, targets)
        assert e.value.code.name == "FAILED_PRECONDITION", "the slow variant cannot run"


def test_upload_and_class_errors_say_what(server, tmp_path):
    with motioncost.Client(server.addr) as client:
        with pytest.raises(ValueError, match="unknown format"):
            client.upload(tmp_path / "notes.txt")
        lone = tmp_path / "01_01.amc"
        lone.write_text(":FULLY-SPECIFIED\n")
        with pytest.raises(ValueError, match="no skeleton"):
            client.upload(lone)
        broken = tmp_path / "broken.bvh"
        broken.write_text("HIERARCHY\nROOT Hips\n{\n")
        with pytest.raises(motioncost.MotionCostError) as e:
            client.upload(broken)
        assert e.value.code.name == "INVALID_ARGUMENT"
        with pytest.raises(ValueError, match="edit 'fast'"):
            client.put_class("x", ["abc"], variants={"v": ["fast"]})
        with pytest.raises(motioncost.MotionCostError) as e:
            client.put_class("x", ["no-such-clip"])
        assert e.value.code.name in ("NOT_FOUND", "INVALID_ARGUMENT"), e.value
