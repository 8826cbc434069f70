"""The asyncio client: `motioncost.Client`'s calls on grpc.aio.

    async with motioncost.aio.Client("127.0.0.1:50051") as client:
        seconds = await client.path_cost("soldier:run", starts, targets)
        async with client.path_cost_stream("soldier:run") as pc:
            seconds = await pc(starts, targets)

Arguments, answers and errors are those of the blocking client.

Streams here write a message only once the server has answered the one
before it (and the call's headers are in): grpc.aio reports a write that
meets a call the server has just ended as INTERNAL "Internal error from
Core" in place of the server's status (grpc/grpc#36066), so a refused
token or a bad batch would lose its code and field if writes ran ahead.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import grpc
import grpc.aio
import numpy as np
import numpy.typing as npt

from . import _wire
from ._client import CHANNEL_OPTIONS, PATH_COST_METHOD, channel_target, metadata_for
from ._errors import MotionCostError, error, from_rpc_error
from ._types import (
    ActorLike,
    CostMap,
    MapOptions,
    ModelLike,
    Reach,
    Selection,
    WorldLike,
    as_model,
    map_options,
    world_ref,
)
from .v1 import (
    clips_pb2,
    clips_pb2_grpc,
    costmaps_pb2_grpc,
    graphs_pb2,
    graphs_pb2_grpc,
    queries_pb2,
    queries_pb2_grpc,
    worlds_pb2_grpc,
)

__all__ = ["Client", "PathCostStream"]


async def _opened(call: Any) -> None:
    """Waits for a streaming call's headers; raises the server's refusal
    (a bad token, an unknown method) if it sent its status at once."""
    await call.initial_metadata()
    if call.done():
        code = await call.code()
        if code != grpc.StatusCode.OK:
            raise error(code, await call.details(), await call.trailing_metadata())


async def _answer(call: Any, request: Any) -> Any:
    """Writes `request` on an open call and reads its one answer."""
    await call.write(request)
    answer = await call.read()
    if answer is grpc.aio.EOF:
        code = await call.code()
        if code != grpc.StatusCode.OK:
            raise error(code, await call.details(), await call.trailing_metadata())
        raise MotionCostError(grpc.StatusCode.UNAVAILABLE, "the server ended the stream without an answer")
    return answer


async def _finish(call: Any) -> None:
    """Half-closes an open call and waits for the server to end it."""
    await call.done_writing()
    if await call.read() is not grpc.aio.EOF:
        raise MotionCostError(grpc.StatusCode.DATA_LOSS, "the server answered more than it was asked")


class Stubs:
    """The generated asyncio stubs of every service."""

    def __init__(self, channel: grpc.aio.Channel):
        self.clips = clips_pb2_grpc.ClipServiceStub(channel)
        self.graphs = graphs_pb2_grpc.GraphServiceStub(channel)
        self.costmaps = costmaps_pb2_grpc.CostMapServiceStub(channel)
        self.queries = queries_pb2_grpc.QueryServiceStub(channel)
        self.worlds = worlds_pb2_grpc.WorldServiceStub(channel)


class Client:
    """`motioncost.Client` on asyncio: create it inside the event loop that
    uses it, and close it with `await client.close()` or `async with`."""

    def __init__(
        self,
        server: str,
        token: str | None = None,
        tls_ca: str | Path | None = None,
        timeout_s: float | None = 60.0,
    ):
        target, ca, secure = channel_target(server, tls_ca)
        self.server = server
        self.timeout_s = timeout_s
        self.metadata = metadata_for(token)
        if secure:
            credentials = grpc.ssl_channel_credentials(root_certificates=ca)
            self._channel = grpc.aio.secure_channel(target, credentials, options=CHANNEL_OPTIONS)
        else:
            self._channel = grpc.aio.insecure_channel(target, options=CHANNEL_OPTIONS)
        self.stubs = Stubs(self._channel)
        self._path_cost = self._channel.stream_stream(
            PATH_COST_METHOD,
            request_serializer=_wire.encode_identity,
            response_deserializer=queries_pb2.PathCostAnswers.FromString,
        )

    async def close(self) -> None:
        await self._channel.close()

    async def __aenter__(self) -> Client:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    def _timeout(self, timeout_s: float | None) -> float | None:
        if timeout_s is None:
            return self.timeout_s
        return None if math.isinf(timeout_s) else timeout_s

    async def path_cost(
        self,
        model: ModelLike,
        starts: npt.ArrayLike,
        targets: npt.ArrayLike,
        world: WorldLike = None,
        options: MapOptions | None = None,
        batch_size: int = _wire.DEFAULT_BATCH,
        **map_keywords: Any,
    ) -> npt.NDArray[np.float64]:
        """See `motioncost.Client.path_cost`."""
        m = as_model(model)
        s, t = _wire.queries(starts, targets)
        if batch_size < 1:
            raise ValueError(f"batch_size {batch_size}: must be at least 1")
        out = np.empty(len(s), dtype=np.float64)
        if len(s) == 0:
            return out
        writer = _wire.BatchWriter(m, map_options(options, map_keywords).to_pb(world_ref(world)))
        call = self._path_cost(timeout=self.timeout_s, metadata=self.metadata)
        try:
            await _opened(call)
            for at in range(0, len(s), batch_size):
                answers = await _answer(call, writer.batch(s[at : at + batch_size], t[at : at + batch_size]))
                out[at : at + batch_size] = _wire.seconds_of(answers, min(batch_size, len(s) - at))
            await _finish(call)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        finally:
            if not call.done():  # an answer that made no sense
                call.cancel()
        return out

    def path_cost_stream(
        self,
        model: ModelLike,
        world: WorldLike = None,
        options: MapOptions | None = None,
        **map_keywords: Any,
    ) -> PathCostStream:
        """See `motioncost.Client.path_cost_stream`; use with `async with`,
        and `await pc(starts, targets)`."""
        writer = _wire.BatchWriter(as_model(model), map_options(options, map_keywords).to_pb(world_ref(world)))
        return PathCostStream(self, writer)

    async def cost_map(
        self,
        model: ModelLike,
        start: Sequence[float] | None = None,
        world: WorldLike = None,
        options: MapOptions | None = None,
        png: bool = False,
        progress: _wire.ProgressCallback | None = None,
        timeout_s: float | None = None,
        **map_keywords: Any,
    ) -> CostMap:
        """See `motioncost.Client.cost_map`."""
        request = _wire.cost_map_request(
            as_model(model), map_options(options, map_keywords).to_pb(world_ref(world)), start, png
        )
        try:
            call = self.stubs.costmaps.ComputeCostMap(request, timeout=self._timeout(timeout_s), metadata=self.metadata)
            async for event in call:
                if event.HasField("map"):
                    return _wire.cost_map(event.map)
                if progress is not None:
                    progress(event.progress.phase, event.progress.fraction)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        raise MotionCostError(grpc.StatusCode.DATA_LOSS, "the server ended ComputeCostMap without a map")

    async def reach_first(
        self,
        me: ActorLike,
        opponents: Sequence[ActorLike],
        action_time: float = 0.0,
        margin: float = 0.0,
        target: Sequence[float] | None = None,
        probabilistic: bool = False,
        sigma: float | None = None,
        max_cells: int = 0,
        png: bool = False,
        world: WorldLike = None,
        options: MapOptions | None = None,
        **map_keywords: Any,
    ) -> Reach:
        """See `motioncost.Client.reach_first`."""
        request = _wire.reach_request(
            me,
            opponents,
            map_options(options, map_keywords).to_pb(world_ref(world)),
            action_time,
            margin,
            target,
            probabilistic,
            sigma,
            max_cells,
            png,
        )
        call = self.stubs.queries.ReachFirst(timeout=self.timeout_s, metadata=self.metadata)
        try:
            await _opened(call)
            answer = await _answer(call, request)
            await _finish(call)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        return _wire.reach(answer)

    async def select(
        self,
        class_name: str,
        start: Sequence[float],
        goal: Sequence[float],
        behaviors: Iterable[str],
        variant: str | None = None,
        world: WorldLike = None,
        options: MapOptions | None = None,
        **map_keywords: Any,
    ) -> Selection:
        """See `motioncost.Client.select`."""
        request = _wire.select_request(
            class_name, variant, start, goal, behaviors, map_options(options, map_keywords).to_pb(world_ref(world))
        )
        try:
            response = await self.stubs.queries.SelectBehavior(request, timeout=self.timeout_s, metadata=self.metadata)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        return _wire.selection(response)

    async def upload(
        self,
        *paths: str | Path,
        skeleton: str | Path | None = None,
        labels: Iterable[str] | None = None,
        unit: str | None = None,
        accept_implausible: bool = False,
    ) -> list[clips_pb2.Clip]:
        """See `motioncost.Client.upload`."""
        skeletons: dict[Path, clips_pb2.Clip] = {}

        async def send(path: Path, header: clips_pb2.UploadHeader) -> clips_pb2.Clip:
            try:
                answer = await self.stubs.clips.Upload(
                    _wire.upload_messages(header, path), timeout=self.timeout_s, metadata=self.metadata
                )
            except grpc.RpcError as e:
                raise from_rpc_error(e) from None
            return answer.clip

        async def skeleton_of(path: Path) -> clips_pb2.Clip:
            key = path.resolve()
            if key not in skeletons:
                header = _wire.upload_header(path, clips_pb2.CLIP_FORMAT_ASF, unit, (), accept_implausible)
                skeletons[key] = await send(path, header)
            return skeletons[key]

        named = await skeleton_of(Path(skeleton)) if skeleton is not None else None
        clips = []
        for p in map(Path, paths):
            fmt = _wire.clip_format(p)
            if fmt == clips_pb2.CLIP_FORMAT_ASF:
                clips.append(await skeleton_of(p))
                continue
            skeleton_id = ""
            if fmt == clips_pb2.CLIP_FORMAT_AMC:
                asf = named or (await skeleton_of(found) if (found := _wire.find_skeleton(p)) else None)
                if asf is None:
                    raise ValueError(f"{p}: no skeleton given and no SUBJECT.asf beside it")
                skeleton_id = asf.id
            clips.append(await send(p, _wire.upload_header(p, fmt, unit, labels, accept_implausible, skeleton_id)))
        return clips

    async def put_class(
        self,
        name: str,
        clips: Iterable[Any],
        variants: dict[str, Iterable[str] | str] | None = None,
        fps: float | None = None,
        window: int | None = None,
        threshold_percentile: float | None = None,
        threshold: float | None = None,
        arrival_spread: float | None = None,
        mirror: bool | None = None,
        endurance: str | dict[str, float] | None = None,
    ) -> graphs_pb2.AgentClass:
        """See `motioncost.Client.put_class`."""
        request = _wire.put_class_request(
            name, clips, variants, fps, window, threshold_percentile, threshold, arrival_spread, mirror, endurance
        )
        try:
            return await self.stubs.graphs.PutClass(request, timeout=self.timeout_s, metadata=self.metadata)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None

    async def build(
        self,
        class_name: str,
        progress: _wire.ProgressCallback | None = None,
        timeout_s: float | None = None,
    ) -> graphs_pb2.Graph:
        """See `motioncost.Client.build`."""
        request = graphs_pb2.BuildGraphRequest(class_name=class_name)
        try:
            call = self.stubs.graphs.BuildGraph(request, timeout=self._timeout(timeout_s), metadata=self.metadata)
            async for event in call:
                if event.HasField("graph"):
                    return event.graph
                if progress is not None:
                    progress(event.progress.phase, event.progress.fraction)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        raise MotionCostError(grpc.StatusCode.DATA_LOSS, "the server ended BuildGraph without a graph")

    async def graph(self, class_name: str) -> graphs_pb2.Graph:
        """See `motioncost.Client.graph`."""
        try:
            return await self.stubs.graphs.GetGraph(
                graphs_pb2.GetGraphRequest(class_name=class_name), timeout=self.timeout_s, metadata=self.metadata
            )
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None


class PathCostStream:
    """An open PathCost call on asyncio: `await pc(starts, targets)`. One
    call at a time: await each before the next."""

    def __init__(self, client: Client, writer: _wire.BatchWriter):
        self._client = client
        self._writer = writer
        self._call: Any = None
        self._failed = False

    async def __aenter__(self) -> PathCostStream:
        self._call = self._client._path_cost(metadata=self._client.metadata)
        try:
            await _opened(self._call)
        except MotionCostError:
            self._failed = True
            raise
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def __call__(
        self, starts: npt.ArrayLike, targets: npt.ArrayLike, model: ModelLike | None = None
    ) -> npt.NDArray[np.float64]:
        """See `motioncost.PathCostStream.__call__`."""
        if self._failed:
            raise RuntimeError("this path-cost stream is closed")
        if self._call is None:
            raise RuntimeError("open the stream with `async with client.path_cost_stream(…) as pc`")
        s, t = _wire.queries(starts, targets)
        m = as_model(model) if model is not None else None
        n = len(s)
        out = np.empty(n, dtype=np.float64)
        size = _wire.DEFAULT_BATCH
        try:
            for at in range(0, n, size):
                answers = await _answer(self._call, self._writer.batch(s[at : at + size], t[at : at + size], model=m))
                out[at : at + size] = _wire.seconds_of(answers, min(size, n - at))
        except grpc.RpcError as e:
            self._failed = True
            raise from_rpc_error(e) from None
        except MotionCostError:
            self._failed = True
            raise
        return out

    async def close(self) -> None:
        call, self._call = self._call, None
        if call is None:
            return
        try:
            await call.done_writing()
            while await call.read() is not grpc.aio.EOF:
                pass
        except grpc.RpcError:
            pass


