"""Python stubs for motioncost's proto, generated on demand.

The stubs are never committed: `generate()` runs grpcio-tools' protoc on
`proto/motioncost/v1/*.proto` into `clients/python/build/stubs-HASH/`, where
HASH names the proto files' contents and the protoc's version, so an
edited proto or another grpcio-tools gets fresh stubs and stale ones are
never imported. Generation writes into a temporary folder and renames it
into place, so two processes generating at once cannot see half a set.

    python3 clients/python/motioncost_client/_stubs.py [--force]
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
# clients/python/motioncost_client -> the repository root.
REPO = HERE.parents[2]
PROTO_ROOT = REPO / "proto"
PROTO_DIR = PROTO_ROOT / "motioncost" / "v1"
BUILD = HERE.parent / "build"


def _protos() -> list[Path]:
    protos = sorted(PROTO_DIR.glob("*.proto"))
    if not protos:
        raise FileNotFoundError(f"no .proto files in {PROTO_DIR}")
    return protos


def _protoc_version() -> str:
    try:
        from importlib.metadata import version

        return version("grpcio-tools")
    except Exception:  # not installed: generate() will say so
        return "unknown"


def stub_dir() -> Path:
    """Where the stubs of the current proto files go."""
    digest = hashlib.sha256(_protoc_version().encode())
    for proto in _protos():
        digest.update(proto.name.encode() + b"\0" + proto.read_bytes() + b"\0")
    return BUILD / f"stubs-{digest.hexdigest()[:16]}"


def generate(force: bool = False) -> Path:
    """Generates the stubs unless they already exist; returns their folder."""
    out = stub_dir()
    if out.is_dir() and not force:
        return out
    try:
        from grpc_tools import protoc
    except ImportError as e:
        raise RuntimeError(
            "grpcio-tools is missing: python3 -m pip install -r "
            f"{HERE.parent / 'requirements.txt'}"
        ) from e
    BUILD.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="tmp-", dir=BUILD))
    try:
        include = Path(protoc.__file__).resolve().parent / "_proto"
        args = [
            "grpc_tools.protoc",
            f"-I{PROTO_ROOT}",
            f"-I{include}",
            f"--python_out={tmp}",
            f"--grpc_python_out={tmp}",
            *(str(p) for p in _protos()),
        ]
        if protoc.main(args) != 0:
            raise RuntimeError(f"protoc failed on {PROTO_DIR}")
        if force and out.exists():
            shutil.rmtree(out)
        try:
            os.rename(tmp, out)
        except OSError:
            if not out.is_dir():  # not a concurrent generate() that won
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def load():
    """Generates the stubs if needed and puts them on `sys.path`."""
    out = str(generate())
    if out not in sys.path:
        sys.path.insert(0, out)
    return out


if __name__ == "__main__":
    print(generate(force="--force" in sys.argv[1:]))
