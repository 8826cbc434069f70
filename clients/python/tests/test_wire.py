"""The columnar batch written from array bytes is the protobuf message
protobuf itself would write (no server needed)."""

from __future__ import annotations

import numpy as np

import motioncost
from motioncost import _wire
from motioncost.v1 import queries_pb2


def test_batch_bytes_are_the_protobuf_message():
    rng = np.random.default_rng(8)
    starts = rng.normal(size=(300, 3)) * 1e3
    targets = rng.normal(size=(300, 2))
    ids = np.arange(300, dtype=np.uint64) * np.uint64(2**40)
    model = motioncost.Model("soldier", "walk", "wounded")
    options = motioncost.MapOptions(size_m=20.0, cells=12, speed=1.5).to_pb()
    writer = _wire.BatchWriter(model, options)
    for with_ids in (None, ids):
        sent = queries_pb2.PathCostBatch.FromString(writer.batch(starts, targets, ids=with_ids))
        expected = queries_pb2.PathCostBatch(options=options)
        c = expected.columns
        c.model.CopyFrom(model.to_pb())
        if with_ids is not None:
            c.ids.extend(int(i) for i in with_ids)
        c.start_x_m.extend(starts[:, 0])
        c.start_y_m.extend(starts[:, 1])
        c.start_heading_rad.extend(starts[:, 2])
        c.target_x_m.extend(targets[:, 0])
        c.target_y_m.extend(targets[:, 1])
        assert sent == expected
    other = queries_pb2.PathCostBatch.FromString(writer.batch(starts[:1], targets[:1], model=motioncost.Model("a", "b")))
    assert (other.columns.model.class_name, other.columns.model.behavior) == ("a", "b")
    # A column of a strided view is written in order.
    view = np.asfortranarray(starts)
    assert writer.batch(view, targets) == writer.batch(starts, targets)
