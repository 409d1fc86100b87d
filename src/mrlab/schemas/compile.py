"""Compile `schemas/**/*.proto` into one FileDescriptorSet (`schemas/mrlab.binpb`).

The compiled set is committed; `tests/schemas/test_compiled_current.py` fails when it is
stale. Run `python -m mrlab.schemas.compile` after editing a `.proto` (needs the dev
extra, grpcio-tools, which bundles protoc).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from google.protobuf import descriptor_pb2

from mrlab.schemas.paths import COMPILED, SCHEMAS_DIR


def proto_files(root: Path = SCHEMAS_DIR) -> list[Path]:
    """Every .proto under the schemas folder, in a stable order."""
    return sorted(p.relative_to(root) for p in root.rglob("*.proto"))


def compile_descriptor_set(root: Path = SCHEMAS_DIR) -> bytes:
    """Run protoc (from grpcio-tools) and return a deterministic FileDescriptorSet."""
    import grpc_tools  # deferred: optional extra dev (grpc_tools)
    from grpc_tools import protoc  # deferred: optional extra dev (grpc_tools)

    include = Path(grpc_tools.__file__).parent / "_proto"
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "set.binpb"
        args = [
            "protoc",
            f"-I{root}",
            f"-I{include}",
            "--include_imports",
            f"--descriptor_set_out={out}",
            *[str(p) for p in proto_files(root)],
        ]
        rc = protoc.main(args)
        if rc != 0:
            raise RuntimeError(f"protoc failed with exit code {rc}: {' '.join(args)}")
        fds = descriptor_pb2.FileDescriptorSet.FromString(out.read_bytes())
    return fds.SerializeToString(deterministic=True)


def main() -> int:
    data = compile_descriptor_set()
    COMPILED.write_bytes(data)
    print(f"wrote {COMPILED} ({len(data)} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
