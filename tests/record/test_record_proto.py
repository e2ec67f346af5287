"""The committed generated modules match the .proto sources and the pinned protobuf runtime."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

import edlc.record.proto as proto_pkg

PROTO_DIR = Path(proto_pkg.__file__).parent
ROOT = PROTO_DIR.parents[2]


def test_gencode_version_is_compatible_with_the_runtime() -> None:
    runtime = tuple(int(x) for x in version("protobuf").split(".")[:3])
    for module in sorted(PROTO_DIR.glob("*_pb2.py")):
        m = re.search(r"Protobuf Python Version: (\d+)\.(\d+)\.(\d+)", module.read_text())
        assert m, module
        gencode = tuple(int(x) for x in m.groups())
        assert gencode[0] == runtime[0] and gencode <= runtime, (module.name, gencode, runtime)


def test_generated_modules_are_up_to_date(tmp_path: Path) -> None:
    pytest.importorskip("grpc_tools", reason="grpcio-tools (the dev extra) regenerates the code")
    for proto in PROTO_DIR.glob("*.proto"):
        dest = tmp_path / "edlc" / "record" / "proto"
        dest.mkdir(parents=True, exist_ok=True)
        shutil.copy(proto, dest / proto.name)
    protos = [f"edlc/record/proto/{p.name}" for p in sorted(PROTO_DIR.glob("*.proto"))]
    subprocess.run(
        [
            sys.executable,
            "-m",
            "grpc_tools.protoc",
            "-I",
            ".",
            "--python_out=.",
            "--pyi_out=.",
            *protos,
        ],
        cwd=tmp_path,
        check=True,
    )
    for generated in sorted((tmp_path / "edlc" / "record" / "proto").glob("*_pb2.py*")):
        committed = PROTO_DIR / generated.name
        assert committed.read_text() == generated.read_text(), (
            f"{committed.relative_to(ROOT)} is stale: run scripts/gen_proto.sh"
        )
