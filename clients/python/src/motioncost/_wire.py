"""Messages to and from the wire, shared by the blocking and the asyncio
clients: numpy arrays in, numpy arrays out.

A path-cost batch goes in its columnar form (`PathCostColumns`): one packed
`repeated double` per coordinate. A packed double field is its tag, its
length and the values as little-endian float64, so a batch is written
here from the arrays' bytes (`tobytes()`), with the rest of the message
(model, options) serialized by protobuf once per call and reused for every
batch. The result is an ordinary `PathCostBatch` that any protobuf parser
reads; the tests check it against protobuf's own encoding.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path

import numpy as np
import numpy.typing as npt

from ._types import (
    CostMap,
    Model,
    Reach,
    ReachCell,
    Selection,
    as_actor,
    point_pb,
    pose_pb,
)
from .v1 import clips_pb2, common_pb2, costmaps_pb2, graphs_pb2, queries_pb2

# Upload chunk size: well under gRPC's default 4 MiB message limit.
CHUNK_BYTES = 64 * 1024
# Queries per path-cost batch: 4096 is 160 KiB on the wire and keeps one
# batch's work short enough that the stream's answers flow steadily.
DEFAULT_BATCH = 4096

# PathCostBatch.columns and PathCostColumns' fields, as (number << 3) | 2
# (length-delimited).
_BATCH_COLUMNS = bytes([(3 << 3) | 2])
_COLUMN_TAGS = [bytes([(n << 3) | 2]) for n in range(8)]  # 1 model, 2 ids, 3..7 values


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        low = n & 0x7F
        n >>= 7
        if n:
            out.append(low | 0x80)
        else:
            out.append(low)
            return bytes(out)


def _packed(number: int, values: npt.NDArray, dtype: str) -> bytes:
    raw = np.ascontiguousarray(values, dtype=dtype).tobytes()
    return _COLUMN_TAGS[number] + _varint(len(raw)) + raw


def queries(starts, targets) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """`starts` (N, 3) as x_m, y_m, heading_rad, or one (3,) start for every
    target, and `targets` (N, 2) as x_m, y_m: checked float64 arrays."""
    s = np.asarray(starts, dtype=np.float64)
    t = np.asarray(targets, dtype=np.float64)
    if t.ndim != 2 or t.shape[1] != 2:
        raise ValueError(f"targets: expected shape (N, 2) as x_m, y_m; got {t.shape}")
    if s.shape == (3,):
        s = np.broadcast_to(s, (len(t), 3))
    if s.ndim != 2 or s.shape[1] != 3:
        raise ValueError(f"starts: expected shape (N, 3) as x_m, y_m, heading_rad, or (3,); got {s.shape}")
    if len(s) != len(t):
        raise ValueError(f"starts has {len(s)} rows and targets {len(t)}: one start per target")
    for name, a, columns in (("starts", s, ("x_m", "y_m", "heading_rad")), ("targets", t, ("x_m", "y_m"))):
        bad = ~np.isfinite(a)
        if bad.any():
            row, col = (int(i) for i in np.argwhere(bad)[0])
            raise ValueError(f"{name}[{row}, {col}] ({columns[col]}) is {a[row, col]}, not a finite number")
    return s, t


class BatchWriter:
    """Writes PathCostBatch messages of one model and one map."""

    def __init__(self, model: Model, options: common_pb2.MapOptions):
        head = queries_pb2.PathCostBatch(options=options).SerializeToString()
        self._head = head
        self._model = model
        self._model_field = self._model_bytes(model)

    @staticmethod
    def _model_bytes(model: Model) -> bytes:
        raw = model.to_pb().SerializeToString()
        return _COLUMN_TAGS[1] + _varint(len(raw)) + raw

    def batch(
        self,
        starts: npt.NDArray[np.float64],
        targets: npt.NDArray[np.float64],
        ids: npt.NDArray[np.uint64] | None = None,
        model: Model | None = None,
    ) -> bytes:
        """One batch of checked arrays (see `queries`)."""
        parts = [self._model_field if model in (None, self._model) else self._model_bytes(model)]
        if ids is not None:
            parts.append(_packed(2, ids, "<u8"))
        for number, column in ((3, starts[:, 0]), (4, starts[:, 1]), (5, starts[:, 2]), (6, targets[:, 0]), (7, targets[:, 1])):
            parts.append(_packed(number, column, "<f8"))
        columns = b"".join(parts)
        return b"".join((self._head, _BATCH_COLUMNS, _varint(len(columns)), columns))

    def batches(self, starts, targets, size: int) -> Iterator[bytes]:
        for at in range(0, len(starts), size):
            yield self.batch(starts[at : at + size], targets[at : at + size])


def encode_identity(message: bytes) -> bytes:
    return message


def decode_answers(data: bytes) -> queries_pb2.PathCostAnswers:
    return queries_pb2.PathCostAnswers.FromString(data)


def seconds_of(answers: queries_pb2.PathCostAnswers, expected: int) -> npt.NDArray[np.float64]:
    """A columnar answer's seconds, NaN where unreachable."""
    if not answers.HasField("columns"):
        raise RuntimeError("the server answered a columnar batch in rows; is it older than this client?")
    c = answers.columns
    seconds = np.array(c.seconds, dtype=np.float64)
    reachable = np.array(c.reachable, dtype=bool)
    if len(seconds) != expected or len(reachable) != expected:
        raise RuntimeError(f"the server answered {len(seconds)} of {expected} queries")
    seconds[~reachable] = np.nan
    return seconds


def cost_map_request(model: Model, options: common_pb2.MapOptions, start, png: bool) -> costmaps_pb2.ComputeCostMapRequest:
    request = costmaps_pb2.ComputeCostMapRequest(model=model.to_pb(), options=options, png=png)
    if start is not None:
        request.start.CopyFrom(pose_pb(start, "start"))
    return request


def cost_map(m: costmaps_pb2.CostMap) -> CostMap:
    n = m.cells_x * m.cells_y
    seconds = np.frombuffer(m.seconds_f32, dtype="<f4", count=n).astype(np.float64)
    reachable = np.unpackbits(np.frombuffer(m.reachable, dtype=np.uint8), bitorder="little")[:n].astype(bool)
    seconds[~reachable] = np.nan
    anchor = (m.anchor.x_m, m.anchor.y_m, m.anchor.heading_rad) if m.HasField("anchor") else None
    return CostMap(
        seconds=seconds.reshape(m.cells_y, m.cells_x),
        origin=(m.origin_col, m.origin_row),
        cell_size_m=m.cell_size_m,
        stats=m.stats,
        cache_key=m.cache_key,
        cached=m.cached,
        anchor=anchor,
        png=m.png,
    )


def reach_request(
    me,
    opponents,
    options: common_pb2.MapOptions,
    action_time: float,
    margin: float,
    target,
    probabilistic: bool,
    sigma: float | None,
    max_cells: int,
    png: bool,
    id: int = 0,
) -> queries_pb2.ReachFirstRequest:
    if isinstance(opponents, (tuple, list)) and len(opponents) == 0:
        raise ValueError("opponents: at least one opponent is needed")
    request = queries_pb2.ReachFirstRequest(
        id=id,
        agent=as_actor(me, "me").to_pb("me"),
        opponents=[as_actor(o, f"opponents[{i}]").to_pb(f"opponents[{i}]") for i, o in enumerate(opponents)],
        action_time_s=float(action_time),
        margin_s=float(margin),
        options=options,
        probabilistic=probabilistic or sigma is not None,
        max_cells=int(max_cells),
        png=png,
    )
    if target is not None:
        request.target.CopyFrom(point_pb(target, "target"))
    if sigma is not None:
        request.arrival_spread_s = float(sigma)
    return request


def _cell(c: queries_pb2.ReachCell) -> ReachCell:
    nan = float("nan")
    return ReachCell(
        col=c.col,
        row=c.row,
        x_m=c.x_m,
        y_m=c.y_m,
        self_s=c.self_s,
        opponent_s=c.opponent_s if c.opponent_reachable else nan,
        margin_s=c.margin_s if c.opponent_reachable else nan,
        score=c.score,
        p_first=c.p_first,
    )


def reach(answer: queries_pb2.ReachFirstAnswer) -> Reach:
    cells = answer.cells
    reached = np.array([c.opponent_reachable for c in cells], dtype=bool)

    def column(name: str, dtype=np.float64) -> npt.NDArray:
        return np.array([getattr(c, name) for c in cells], dtype=dtype)

    opponent_s = column("opponent_s")
    margin_s = column("margin_s")
    opponent_s[~reached] = np.nan
    margin_s[~reached] = np.nan
    return Reach(
        best=_cell(answer.best) if answer.HasField("best") else None,
        col=column("col", np.int64),
        row=column("row", np.int64),
        x_m=column("x_m"),
        y_m=column("y_m"),
        self_s=column("self_s"),
        opponent_s=opponent_s,
        margin_s=margin_s,
        score=column("score"),
        p_first=column("p_first"),
        png=answer.png,
    )


def select_request(
    class_name: str, variant: str | None, start, goal, behaviors: Iterable[str], options: common_pb2.MapOptions
) -> queries_pb2.SelectBehaviorRequest:
    head, slash, v = class_name.partition("/")
    if slash and variant:
        raise ValueError(f"class {class_name!r} names a variant and variant={variant!r} another")
    behaviors = [behaviors] if isinstance(behaviors, str) else list(behaviors)
    if not behaviors:
        raise ValueError("behaviors: name at least one behavior")
    return queries_pb2.SelectBehaviorRequest(
        class_name=head,
        variant=(v if slash else variant) or "",
        start=pose_pb(start, "start"),
        goal=point_pb(goal, "goal"),
        behaviors=behaviors,
        options=options,
    )


def selection(response: queries_pb2.SelectBehaviorResponse) -> Selection:
    return Selection(
        best=response.best or None,
        seconds={c.behavior: (c.seconds if c.reachable else float("nan")) for c in response.costs},
    )


# Uploads ---------------------------------------------------------------

_FORMATS = {
    ".bvh": clips_pb2.CLIP_FORMAT_BVH,
    ".asf": clips_pb2.CLIP_FORMAT_ASF,
    ".amc": clips_pb2.CLIP_FORMAT_AMC,
}


def clip_format(path: Path) -> int:
    try:
        return _FORMATS[path.suffix.lower()]
    except KeyError:
        raise ValueError(f"{path}: unknown format: expected a .bvh, .asf or .amc file") from None


def find_skeleton(amc: Path) -> Path | None:
    """The CMU sibling `SUBJECT.asf` of `SUBJECT_TRIAL.amc`, or the only
    `.asf` in its folder (as `motioncost client upload`)."""
    sibling = amc.with_name(amc.stem.split("_")[0] + ".asf")
    if sibling.is_file():
        return sibling
    found = [p for p in amc.parent.iterdir() if p.suffix.lower() == ".asf"]
    return found[0] if len(found) == 1 else None


def upload_header(path: Path, format: int, unit: str | None, labels, accept_implausible: bool, skeleton_id: str = "") -> clips_pb2.UploadHeader:
    header = clips_pb2.UploadHeader(
        name=path.name,
        format=format,
        unit=unit or "",
        skeleton_id=skeleton_id,
        labels=list(labels or ()),
        accept_implausible=accept_implausible,
    )
    sidecar = path.with_name(path.name + ".labels")
    if format != clips_pb2.CLIP_FORMAT_ASF and sidecar.is_file():
        header.label_ranges = sidecar.read_text()
    return header


def upload_messages(header: clips_pb2.UploadHeader, path: Path) -> Iterator[clips_pb2.UploadRequest]:
    data = path.read_bytes()
    yield clips_pb2.UploadRequest(header=header)
    for at in range(0, len(data), CHUNK_BYTES):
        yield clips_pb2.UploadRequest(chunk=data[at : at + CHUNK_BYTES])


# Classes ---------------------------------------------------------------

#: The endurance presets `put_class(endurance=NAME)` takes, as the CLI's
#: `--endurance NAME` (the library's `Endurance::preset`; a Rust test holds
#: the two equal).
ENDURANCE_PRESETS: dict[str, dict[str, float]] = {
    "soldier": {"critical_speed_mps": 3.5, "reserve_m": 150.0},
}


def put_class_request(
    name: str,
    clips,
    variants,
    fps: float | None,
    window: int | None,
    threshold_percentile: float | None,
    threshold: float | None,
    arrival_spread: float | None,
    mirror: bool | None = None,
    endurance: str | Mapping[str, float] | None = None,
) -> graphs_pb2.PutClassRequest:
    """`clips` are clip ids, Clip messages, or (clip, labels) pairs;
    `variants` maps a name to edits as the CLI spells them
    (`{"wounded": ["no-run", "max-speed=1.6"]}`); `endurance` is a preset's
    name or the settings by their field names."""
    cls = graphs_pb2.AgentClass(name=name)
    for i, clip in enumerate(clips):
        labels: list[str] = []
        if isinstance(clip, tuple):
            clip, labels = clip[0], ([clip[1]] if isinstance(clip[1], str) else list(clip[1]))
        clip_id = clip.id if isinstance(clip, clips_pb2.Clip) else clip
        if not isinstance(clip_id, str) or not clip_id:
            raise ValueError(f"clips[{i}]: expected a clip id, a Clip or (clip, labels), not {clip!r}")
        cls.clips.add(clip_id=clip_id, labels=labels)
    for vname, edits in (variants or {}).items():
        variant = cls.variants.add(name=vname)
        for edit in [edits] if isinstance(edits, str) else edits:
            variant.edits.append(_edit(edit, vname))
    if fps is not None:
        cls.build.fps = fps
    if window is not None:
        cls.build.window = window
    if threshold_percentile is not None and threshold is not None:
        raise ValueError("give threshold_percentile or threshold, not both")
    if threshold_percentile is not None:
        cls.build.threshold_percentile = threshold_percentile
    if threshold is not None:
        cls.build.threshold_m2 = threshold
    if arrival_spread is not None:
        cls.arrival_spread_s = arrival_spread
    if mirror is not None:
        cls.build.mirror = mirror
    if endurance is not None:
        cls.build.endurance.CopyFrom(_endurance(endurance))
    return graphs_pb2.PutClassRequest(**{"class": cls})


def _endurance(endurance: str | Mapping[str, float]) -> graphs_pb2.Endurance:
    """A preset by name, or `{"critical_speed_mps": …, "reserve_m": …}`
    with an optional `recovery_tau_s`; the server checks the values."""
    if isinstance(endurance, str):
        if endurance not in ENDURANCE_PRESETS:
            known = ", ".join(sorted(ENDURANCE_PRESETS))
            raise ValueError(f"endurance {endurance!r}: no such preset (there is: {known})")
        endurance = ENDURANCE_PRESETS[endurance]
    fields = {"critical_speed_mps", "reserve_m", "recovery_tau_s"}
    unknown = sorted(set(endurance) - fields)
    missing = sorted({"critical_speed_mps", "reserve_m"} - set(endurance))
    if unknown or missing:
        wrong = "unknown " + ", ".join(unknown) if unknown else "missing " + ", ".join(missing)
        raise ValueError(f"endurance: {wrong}; give critical_speed_mps, reserve_m and optionally recovery_tau_s")
    return graphs_pb2.Endurance(**{k: float(v) for k, v in endurance.items() if v is not None})


def _edit(text: str, variant: str) -> graphs_pb2.GraphEdit:
    if text.startswith("no-") and len(text) > 3:
        return graphs_pb2.GraphEdit(disable_behavior=text[3:])
    key, sep, value = text.partition("=")
    try:
        number = float(value)
    except ValueError:
        number = None
    if sep and number is not None and key == "max-speed":
        return graphs_pb2.GraphEdit(max_speed_mps=number)
    if sep and number is not None and key == "max-turn-rate":
        return graphs_pb2.GraphEdit(max_turn_rate_rad_per_s=number)
    raise ValueError(f"variant {variant!r}: edit {text!r} is not no-BEHAVIOR, max-speed=M_PER_S or max-turn-rate=RAD_PER_S")


ProgressCallback = Callable[[str, float], None]
