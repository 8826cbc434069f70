#!/usr/bin/env bash
# Generates the Python stubs of proto/motioncost/v1/*.proto into
# clients/python/build/stubs-HASH/ (git-ignored) and prints that folder;
# the same as
#   python3 -m grpc_tools.protoc -I proto --python_out=OUT --grpc_python_out=OUT proto/motioncost/v1/*.proto
# with OUT named by the protos' contents. `--force` regenerates.
# example.py and `import motioncost_client` run this step themselves when
# the stubs are missing.
set -euo pipefail
cd "$(dirname "$0")"
exec python3 motioncost_client/_stubs.py "$@"
