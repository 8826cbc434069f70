"""motioncost from Python: seconds for a human to reach each spot, from a
motioncost server, as numpy arrays.

    import numpy as np
    import motioncost

    with motioncost.Client("127.0.0.1:50051") as client:
        starts = np.zeros((3, 3))                       # x_m, y_m, heading_rad
        targets = np.array([[3.0, 0.0], [0.0, 4.0], [1e3, 0.0]])
        seconds = client.path_cost("soldier:run", starts, targets)  # NaN: unreachable

`motioncost.aio.Client` makes the same calls on asyncio. The stubs of the
gRPC API (`motioncost.v1.*_pb2`) are generated when the package is built.
"""

from __future__ import annotations

try:
    from .v1 import queries_pb2 as _queries_pb2  # noqa: F401
except ImportError as e:  # pragma: no cover - only from an uninstalled source tree
    raise ImportError(
        "motioncost's generated stubs (motioncost.v1) are missing: install the package "
        "(python3 -m pip install ./clients/python); the source tree alone cannot be imported"
    ) from e

from ._client import Client, PathCostStream
from ._errors import MotionCostError
from ._types import Actor, CostMap, MapOptions, Model, Reach, ReachCell, Selection

__version__ = "0.1.0"

__all__ = [
    "Actor",
    "Client",
    "CostMap",
    "MapOptions",
    "Model",
    "MotionCostError",
    "PathCostStream",
    "Reach",
    "ReachCell",
    "Selection",
]
