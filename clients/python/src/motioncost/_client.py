"""The blocking client: one gRPC channel, numpy in and out."""

from __future__ import annotations

import math
import queue
from collections.abc import Iterable, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import grpc
import numpy as np
import numpy.typing as npt

from . import _wire
from ._errors import MotionCostError, from_rpc_error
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

PATH_COST_METHOD = "/motioncost.v1.QueryService/PathCost"
# The server's largest message by default (serve --max-message-mb 64): a
# large map or a long reach-first answer exceeds gRPC's default 4 MiB.
MAX_MESSAGE_BYTES = 64 << 20
CHANNEL_OPTIONS = [
    ("grpc.max_receive_message_length", MAX_MESSAGE_BYTES),
    ("grpc.max_send_message_length", MAX_MESSAGE_BYTES),
]


def channel_target(server: str, tls_ca: str | Path | None) -> tuple[str, bytes | None, bool]:
    """`host:port` (or `http://` / `https://host:port`): the target, the CA
    certificate's PEM and whether the channel is TLS."""
    secure = tls_ca is not None
    target = server
    for scheme, tls in (("https://", True), ("http://", False)):
        if server.startswith(scheme):
            target, secure = server[len(scheme) :].rstrip("/"), tls or secure
    host, sep, port = target.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(f"server {server!r}: expected host:port, e.g. 127.0.0.1:50051")
    ca = Path(tls_ca).read_bytes() if tls_ca is not None else None
    return target, ca, secure


def metadata_for(token: str | None) -> tuple[tuple[str, str], ...]:
    if token is None:
        return ()
    if not token or any(c in token for c in "\r\n"):
        raise ValueError("token: expected the token `motioncost token add` printed")
    return (("authorization", f"Bearer {token}"),)


class Stubs:
    """The generated stubs of every service, on the client's channel. Pass
    `metadata=client.metadata` to send the token."""

    def __init__(self, channel: grpc.Channel):
        self.clips = clips_pb2_grpc.ClipServiceStub(channel)
        self.graphs = graphs_pb2_grpc.GraphServiceStub(channel)
        self.costmaps = costmaps_pb2_grpc.CostMapServiceStub(channel)
        self.queries = queries_pb2_grpc.QueryServiceStub(channel)
        self.worlds = worlds_pb2_grpc.WorldServiceStub(channel)


class Client:
    """A motioncost server at `server` (`host:port`).

    `token` goes on every call as `authorization: Bearer TOKEN` (for a
    server started with `--tokens`); `tls_ca` (a PEM file) makes the
    channel TLS, trusting that CA; `timeout_s` bounds each call (None: no
    deadline). Every failed call raises `MotionCostError`. Use it as a
    context manager, or call `close()`.
    """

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
            self._channel = grpc.secure_channel(target, credentials, options=CHANNEL_OPTIONS)
        else:
            self._channel = grpc.insecure_channel(target, options=CHANNEL_OPTIONS)
        self.stubs = Stubs(self._channel)
        # PathCost with bytes in: batches are written from the arrays' bytes.
        self._path_cost = self._channel.stream_stream(
            PATH_COST_METHOD,
            request_serializer=_wire.encode_identity,
            response_deserializer=queries_pb2.PathCostAnswers.FromString,
        )

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _timeout(self, timeout_s: float | None) -> float | None:
        """A call's deadline: its own `timeout_s` (math.inf: none), else the
        client's."""
        if timeout_s is None:
            return self.timeout_s
        return None if math.isinf(timeout_s) else timeout_s

    # Queries -------------------------------------------------------------

    def path_cost(
        self,
        model: ModelLike,
        starts: npt.ArrayLike,
        targets: npt.ArrayLike,
        world: WorldLike = None,
        options: MapOptions | None = None,
        batch_size: int = _wire.DEFAULT_BATCH,
        **map_keywords: Any,
    ) -> npt.NDArray[np.float64]:
        """Seconds for `model` to reach each target from its start: `starts`
        (N, 3) as x_m, y_m, heading_rad (or one (3,) start for all) and
        `targets` (N, 2) as x_m, y_m, in world meters. Returns N float64
        seconds, NaN where the target is unreachable or off the map.

        The queries go over one PathCost call in columnar batches of
        `batch_size`, sent while earlier answers come back. In a `world`
        (a stored world's name) each query is answered from its own start.
        """
        m = as_model(model)
        s, t = _wire.queries(starts, targets)
        if batch_size < 1:
            raise ValueError(f"batch_size {batch_size}: must be at least 1")
        out = np.empty(len(s), dtype=np.float64)
        if len(s) == 0:
            return out
        writer = _wire.BatchWriter(m, map_options(options, map_keywords).to_pb(world_ref(world)))
        at = 0
        try:
            call = self._path_cost(
                writer.batches(s, t, batch_size), timeout=self.timeout_s, metadata=self.metadata
            )
            for answers in call:
                k = min(batch_size, len(s) - at)
                out[at : at + k] = _wire.seconds_of(answers, k)
                at += k
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        if at != len(s):
            raise MotionCostError(grpc.StatusCode.DATA_LOSS, f"the server answered {at} of {len(s)} queries")
        return out

    def path_cost_stream(
        self,
        model: ModelLike,
        world: WorldLike = None,
        options: MapOptions | None = None,
        **map_keywords: Any,
    ) -> PathCostStream:
        """One PathCost stream kept open across calls, for step loops:

            with client.path_cost_stream("soldier:run") as pc:
                for step in range(steps):
                    seconds = pc(starts, targets)

        Each call sends one batch and waits for its answer (the same
        arrays and answer as `path_cost`). The stream ends when the block
        does; a server closes one left silent past its --idle-timeout-s.
        """
        writer = _wire.BatchWriter(as_model(model), map_options(options, map_keywords).to_pb(world_ref(world)))
        return PathCostStream(self, writer)

    def cost_map(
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
        """The cost map of `model`: seconds to reach every cell of the grid
        around the agent. `start` (x_m, y_m, heading_rad) is the world pose
        it is computed at in a `world`. `progress(phase, fraction)` is
        called while it computes; `timeout_s` overrides the client's
        (math.inf: no deadline)."""
        request = _wire.cost_map_request(
            as_model(model), map_options(options, map_keywords).to_pb(world_ref(world)), start, png
        )
        try:
            for event in self.stubs.costmaps.ComputeCostMap(
                request, timeout=self._timeout(timeout_s), metadata=self.metadata
            ):
                if event.HasField("map"):
                    return _wire.cost_map(event.map)
                if progress is not None:
                    progress(event.progress.phase, event.progress.fraction)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        raise MotionCostError(grpc.StatusCode.DATA_LOSS, "the server ended ComputeCostMap without a map")

    def reach_first(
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
        """Where `me` gets before every opponent (`motioncost client
        reach`): each actor a `motioncost.Actor` or `(model, (x_m, y_m,
        heading_rad))`. `action_time` and `margin` are seconds; `target`
        scores cells by closeness to a world point. `sigma` (seconds) or
        `probabilistic` ranks every reached cell by `p_first`."""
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
        try:
            call = self.stubs.queries.ReachFirst(iter([request]), timeout=self.timeout_s, metadata=self.metadata)
            for answer in call:
                return _wire.reach(answer)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        raise MotionCostError(grpc.StatusCode.DATA_LOSS, "the server ended ReachFirst without an answer")

    def select(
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
        """The cheapest of `behaviors` from `start` (x_m, y_m,
        heading_rad) to `goal` (x_m, y_m); `class_name` may be
        `CLASS/VARIANT`."""
        request = _wire.select_request(
            class_name, variant, start, goal, behaviors, map_options(options, map_keywords).to_pb(world_ref(world))
        )
        try:
            response = self.stubs.queries.SelectBehavior(request, timeout=self.timeout_s, metadata=self.metadata)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        return _wire.selection(response)

    # Clips, classes, graphs ----------------------------------------------

    def upload(
        self,
        *paths: str | Path,
        skeleton: str | Path | None = None,
        labels: Iterable[str] | None = None,
        unit: str | None = None,
        accept_implausible: bool = False,
    ) -> list[clips_pb2.Clip]:
        """Uploads clips (.bvh, .amc) and skeletons (.asf), as `motioncost
        client upload`: an AMC's skeleton is `skeleton` or the SUBJECT.asf
        beside it (each uploaded once), a `CLIP.labels` sidecar gives
        frame-range labels, and `labels` label every frame. Returns the
        stored clips, in order."""
        skeletons: dict[Path, clips_pb2.Clip] = {}

        def send(path: Path, header: clips_pb2.UploadHeader) -> clips_pb2.Clip:
            try:
                answer = self.stubs.clips.Upload(
                    _wire.upload_messages(header, path), timeout=self.timeout_s, metadata=self.metadata
                )
            except grpc.RpcError as e:
                raise from_rpc_error(e) from None
            return answer.clip

        def skeleton_of(path: Path) -> clips_pb2.Clip:
            key = path.resolve()
            if key not in skeletons:
                header = _wire.upload_header(path, clips_pb2.CLIP_FORMAT_ASF, unit, (), accept_implausible)
                skeletons[key] = send(path, header)
            return skeletons[key]

        named = skeleton_of(Path(skeleton)) if skeleton is not None else None
        clips = []
        for p in map(Path, paths):
            fmt = _wire.clip_format(p)
            if fmt == clips_pb2.CLIP_FORMAT_ASF:
                clips.append(skeleton_of(p))
                continue
            skeleton_id = ""
            if fmt == clips_pb2.CLIP_FORMAT_AMC:
                asf = named or (skeleton_of(found) if (found := _wire.find_skeleton(p)) else None)
                if asf is None:
                    raise ValueError(f"{p}: no skeleton given and no SUBJECT.asf beside it")
                skeleton_id = asf.id
            clips.append(send(p, _wire.upload_header(p, fmt, unit, labels, accept_implausible, skeleton_id)))
        return clips

    def put_class(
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
        """Creates or changes agent class `name` (`motioncost client class
        put`): `clips` are clip ids, uploaded Clips or (clip, labels) pairs;
        `variants` maps a name to its edits, e.g. `{"wounded": ["no-run",
        "max-speed=1.6"]}`; `mirror=True` builds each clip with its left-right
        mirror too (`--mirror`); `endurance` makes the class tire: a preset
        (`"soldier"`, `--endurance soldier`) or `{"critical_speed_mps": 3.5,
        "reserve_m": 150.0}` with an optional `"recovery_tau_s"`. Returns the
        class with its version."""
        request = _wire.put_class_request(
            name, clips, variants, fps, window, threshold_percentile, threshold, arrival_spread, mirror, endurance
        )
        try:
            return self.stubs.graphs.PutClass(request, timeout=self.timeout_s, metadata=self.metadata)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None

    def build(
        self,
        class_name: str,
        progress: _wire.ProgressCallback | None = None,
        timeout_s: float | None = None,
    ) -> graphs_pb2.Graph:
        """Builds the class's motion graph and its variants';
        `progress(phase, fraction)` is called as it goes. Returns the
        graph's report. `timeout_s` overrides the client's (math.inf: no
        deadline)."""
        request = graphs_pb2.BuildGraphRequest(class_name=class_name)
        try:
            for event in self.stubs.graphs.BuildGraph(
                request, timeout=self._timeout(timeout_s), metadata=self.metadata
            ):
                if event.HasField("graph"):
                    return event.graph
                if progress is not None:
                    progress(event.progress.phase, event.progress.fraction)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        raise MotionCostError(grpc.StatusCode.DATA_LOSS, "the server ended BuildGraph without a graph")

    def graph(self, class_name: str) -> graphs_pb2.Graph:
        """The class's built graph: its report, behaviors and top speeds."""
        try:
            return self.stubs.graphs.GetGraph(
                graphs_pb2.GetGraphRequest(class_name=class_name), timeout=self.timeout_s, metadata=self.metadata
            )
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None


_END = object()


class PathCostStream:
    """An open PathCost call: `pc(starts, targets)` sends one batch and
    returns its seconds (see `Client.path_cost_stream`). Not for use from
    several threads at once."""

    def __init__(self, client: Client, writer: _wire.BatchWriter):
        self._writer = writer
        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        self._call = client._path_cost(iter(self._requests.get, _END), metadata=client.metadata)
        self._closed = False

    def __call__(
        self, starts: npt.ArrayLike, targets: npt.ArrayLike, model: ModelLike | None = None
    ) -> npt.NDArray[np.float64]:
        """Seconds from each start to its target, NaN where unreachable;
        `model` changes the stream's model for this batch only."""
        if self._closed:
            raise RuntimeError("this path-cost stream is closed")
        s, t = _wire.queries(starts, targets)
        m = as_model(model) if model is not None else None
        n = len(s)
        if n == 0:
            return np.empty(0, dtype=np.float64)
        size = _wire.DEFAULT_BATCH
        for at in range(0, n, size):
            self._requests.put(self._writer.batch(s[at : at + size], t[at : at + size], model=m))
        out = np.empty(n, dtype=np.float64)
        try:
            for at in range(0, n, size):
                k = min(size, n - at)
                out[at : at + k] = _wire.seconds_of(next(self._call), k)
        except StopIteration:
            self._closed = True
            raise MotionCostError(grpc.StatusCode.UNAVAILABLE, "the server ended the path-cost stream") from None
        except grpc.RpcError as e:
            self._closed = True
            raise from_rpc_error(e) from None
        return out

    def close(self) -> None:
        """Ends the stream (the server's answers so far are all in)."""
        if self._closed:
            return
        self._closed = True
        self._requests.put(_END)
        try:
            for _ in self._call:
                pass
        except grpc.RpcError:
            pass

    def __enter__(self) -> PathCostStream:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
