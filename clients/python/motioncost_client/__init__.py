"""A thin Python client of motioncost's gRPC API, made from the proto alone.

Importing this package generates the stubs if they are missing (see
`_stubs`) and exposes the generated modules and a few helpers:

    import motioncost_client as mc
    channel, api = mc.connect("127.0.0.1:50051")
    clip = mc.upload(api.clips, "16.asf", mc.clips_pb2.CLIP_FORMAT_ASF).clip
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from . import _stubs

_stubs.load()

import grpc  # noqa: E402
from motioncost.v1 import (  # noqa: E402
    clips_pb2,
    clips_pb2_grpc,
    common_pb2,
    costmaps_pb2,
    costmaps_pb2_grpc,
    graphs_pb2,
    graphs_pb2_grpc,
    queries_pb2,
    queries_pb2_grpc,
)

__all__ = [
    "Api",
    "clips_pb2",
    "common_pb2",
    "connect",
    "costmaps_pb2",
    "graphs_pb2",
    "queries_pb2",
    "upload",
]

# Upload chunk size: well under gRPC's default 4 MiB message limit.
CHUNK_BYTES = 64 * 1024


@dataclass
class Api:
    """One stub per motioncost service, sharing a channel."""

    clips: clips_pb2_grpc.ClipServiceStub
    graphs: graphs_pb2_grpc.GraphServiceStub
    costmaps: costmaps_pb2_grpc.CostMapServiceStub
    queries: queries_pb2_grpc.QueryServiceStub


def connect(server: str, timeout_s: float = 10.0) -> tuple[grpc.Channel, Api]:
    """An insecure channel to `host:port`, once it is ready, and its stubs.

    Raises `grpc.FutureTimeoutError` when the server does not answer in
    `timeout_s`.
    """
    channel = grpc.insecure_channel(server)
    grpc.channel_ready_future(channel).result(timeout=timeout_s)
    return channel, Api(
        clips=clips_pb2_grpc.ClipServiceStub(channel),
        graphs=graphs_pb2_grpc.GraphServiceStub(channel),
        costmaps=costmaps_pb2_grpc.CostMapServiceStub(channel),
        queries=queries_pb2_grpc.QueryServiceStub(channel),
    )


def _upload_messages(header: clips_pb2.UploadHeader, data: bytes) -> Iterator:
    yield clips_pb2.UploadRequest(header=header)
    for at in range(0, len(data), CHUNK_BYTES):
        yield clips_pb2.UploadRequest(chunk=data[at : at + CHUNK_BYTES])


def upload(
    stub: clips_pb2_grpc.ClipServiceStub,
    path: str | Path,
    format: int,
    timeout: float | None = None,
    **header,
) -> clips_pb2.UploadResponse:
    """Streams a file to `ClipService.Upload`: the header, then chunks.

    `header` holds further `UploadHeader` fields (`skeleton_id`, `labels`,
    `label_ranges`, `unit`, ...); the name defaults to the file's. The
    clip is parsed and stored before the answer comes.
    """
    path = Path(path)
    header.setdefault("name", path.name)
    head = clips_pb2.UploadHeader(format=format, **header)
    return stub.Upload(_upload_messages(head, path.read_bytes()), timeout=timeout)
