"""The build hook of the motioncost package: `build_py` also runs
grpcio-tools' protoc on proto/motioncost/v1/*.proto, writing the stubs
(`motioncost/v1/*_pb2.py`, their `.pyi` types and `*_pb2_grpc.py`) into the
build directory, so they land in the wheel and never in the source tree.

The protos are found in `proto/` beside this file (an sdist: `sdist`
copies them in) or in the repository's `proto/` two levels up (a build from
the checkout, `pip install ./clients/python`). setuptools' build tree and
egg-info go to a temporary folder of each build, so a build writes nothing
beside the sources and no file of an earlier build reaches a wheel.
"""

from __future__ import annotations

import shutil
import tempfile
from importlib import resources
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.command.sdist import sdist

HERE = Path(__file__).resolve().parent
PROTO_PACKAGE = Path("motioncost") / "v1"


def proto_root() -> Path:
    """The folder that holds motioncost/v1/*.proto."""
    candidates = [HERE / "proto", HERE.parents[1] / "proto"]
    for root in candidates:
        if any((root / PROTO_PACKAGE).glob("*.proto")):
            return root
    looked = ", ".join(str(c / PROTO_PACKAGE) for c in candidates)
    raise SystemExit(f"motioncost: no .proto files in {looked}; build from the repository or its sdist")


def generate_stubs(out: Path) -> None:
    from grpc_tools import protoc

    root = proto_root()
    protos = sorted(str(p) for p in (root / PROTO_PACKAGE).glob("*.proto"))
    include = resources.files("grpc_tools") / "_proto"
    args = [
        "grpc_tools.protoc",
        f"-I{root}",
        f"-I{include}",
        f"--python_out={out}",
        f"--pyi_out={out}",
        f"--grpc_python_out={out}",
        *protos,
    ]
    if protoc.main(args) != 0:
        raise SystemExit(f"motioncost: protoc failed on {root / PROTO_PACKAGE}")
    (out / PROTO_PACKAGE / "__init__.py").write_text(
        '"""Generated from proto/motioncost/v1 when the package was built."""\n'
    )


class BuildPyWithStubs(build_py):
    def run(self) -> None:
        super().run()
        generate_stubs(Path(self.build_lib))


class SdistWithProtos(sdist):
    def make_release_tree(self, base_dir: str, files: list[str]) -> None:
        super().make_release_tree(base_dir, files)
        source = proto_root() / PROTO_PACKAGE
        target = Path(base_dir) / "proto" / PROTO_PACKAGE
        target.mkdir(parents=True, exist_ok=True)
        for proto in source.glob("*.proto"):
            shutil.copy2(proto, target / proto.name)


# Removed when the build's process ends.
_SCRATCH = tempfile.TemporaryDirectory(prefix="motioncost-build-")

setup(
    cmdclass={"build_py": BuildPyWithStubs, "sdist": SdistWithProtos},
    options={
        "build": {"build_base": str(Path(_SCRATCH.name) / "build")},
        "egg_info": {"egg_base": _SCRATCH.name},
    },
)
