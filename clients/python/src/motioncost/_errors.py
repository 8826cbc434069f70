"""Errors as exceptions: every failed call raises `MotionCostError`,
carrying the gRPC code, the server's message and, for INVALID_ARGUMENT,
the request field at fault (the server sends it as a `google.rpc.BadRequest`
violation in the `grpc-status-details-bin` trailer)."""

from __future__ import annotations

from typing import Any

import grpc
from google.rpc import error_details_pb2, status_pb2

_DETAILS_KEY = "grpc-status-details-bin"


class MotionCostError(Exception):
    """A call the server (or the connection) refused.

    `code` is a `grpc.StatusCode` (`code.name` reads "INVALID_ARGUMENT"),
    `message` the server's words, `field` the request field at fault
    (`columns.start_x_m[3]`, `options.grid.cells`) or None.
    """

    def __init__(self, code: grpc.StatusCode, message: str, field: str | None = None):
        self.code = code
        self.message = message
        self.field = field
        where = f" [{field}]" if field else ""
        super().__init__(f"{code.name}{where}: {message}")


def _field(trailers: Any) -> str | None:
    for key, value in trailers or ():
        if key != _DETAILS_KEY:
            continue
        status = status_pb2.Status.FromString(value)
        for detail in status.details:
            if detail.Is(error_details_pb2.BadRequest.DESCRIPTOR):
                bad = error_details_pb2.BadRequest()
                detail.Unpack(bad)
                for violation in bad.field_violations:
                    return violation.field
    return None


def error(code: grpc.StatusCode, details: str | None, trailers: Any) -> MotionCostError:
    """The exception for a call that ended with `code`."""
    try:
        field = _field(trailers)
    except Exception:  # a malformed trailer: the code and message still say what happened
        field = None
    return MotionCostError(code, details or "", field)


def from_rpc_error(e: grpc.RpcError) -> MotionCostError:
    """The exception for a failed call (sync or asyncio)."""
    code = e.code() if callable(getattr(e, "code", None)) else grpc.StatusCode.UNKNOWN
    details = e.details() if callable(getattr(e, "details", None)) else str(e)
    trailers = e.trailing_metadata() if callable(getattr(e, "trailing_metadata", None)) else None
    return error(code, details, trailers)
