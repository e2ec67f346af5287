"""The kernels' disk cache cannot go stale (issue 27): it is keyed by every file of the package.

numba's own ``cache=True`` keys a kernel on its own file: a changed constant in *another* file is
served the old compiled code. A small package whose kernel (through ``edlc._jit.njit``, the real
numba JIT) reads a constant from another module is run in fresh processes before and after the
constant changes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from edlc._jit import JIT

pytestmark = pytest.mark.skipif(not JIT, reason="the disk cache exists only with numba's JIT")

KERNEL = """\
from edlc._jit import njit
from stalepkg.consts import K


@njit
def add_k(x):
    return x + K
"""

RUN = """\
import json
from stalepkg.kern import add_k
value = add_k(1)
print(json.dumps({
    "value": value,
    "hits": sum(add_k.stats.cache_hits.values()),
    "index": add_k._cache._cache_file._index_path,
}))
"""


def _package(tmp_path: Path) -> Path:
    pkg = tmp_path / "stalepkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "consts.py").write_text("K = 1\n")
    (pkg / "kern.py").write_text(KERNEL)
    return pkg


def _run(tmp_path: Path, **env: str) -> dict[str, object]:
    base = {k: v for k, v in os.environ.items() if k not in ("EDLC_NO_JIT", "NUMBA_CACHE_DIR")}
    base |= {"PYTHONPATH": str(tmp_path), "PYTHONDONTWRITEBYTECODE": "1", **env}
    out = subprocess.run(
        [sys.executable, "-c", RUN], cwd=tmp_path, env=base, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    result: dict[str, object] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def test_a_constant_changed_in_another_file_is_compiled_anew(tmp_path: Path) -> None:
    pkg = _package(tmp_path)
    old = pkg / "__pycache__" / "jit-0123456789abcdef"  # a folder of another digest, long unused
    old.mkdir(parents=True)
    os.utime(old, (time.time() - 3600, time.time() - 3600))

    first = _run(tmp_path)
    assert first["value"] == 2 and first["hits"] == 0
    index = Path(str(first["index"]))
    assert index.parent.parent == pkg / "__pycache__" and index.parent.name.startswith("jit-")
    assert index.exists()
    assert not old.exists()  # pruned

    warm = _run(tmp_path)
    assert warm == {**first, "hits": 1}  # served from the cache

    (pkg / "consts.py").write_text("K = 40\n")  # the kernel's own file is unchanged
    changed = _run(tmp_path)
    assert changed["value"] == 41 and changed["hits"] == 0
    assert changed["index"] != first["index"]


def test_numba_cache_dir_holds_the_digest_folders(tmp_path: Path) -> None:
    pkg = _package(tmp_path)
    cache = tmp_path / "numba-cache"
    first = _run(tmp_path, NUMBA_CACHE_DIR=str(cache))
    assert first["value"] == 2
    index = Path(str(first["index"]))
    assert index.is_relative_to(cache) and index.parent.name.startswith("jit-")
    assert not (pkg / "__pycache__").exists()

    (pkg / "consts.py").write_text("K = 40\n")
    changed = _run(tmp_path, NUMBA_CACHE_DIR=str(cache))
    assert changed["value"] == 41 and changed["hits"] == 0


RUN_TWO = """\
import json, sys
from stalepkg.kern import add_k
value = add_k(1) if sys.argv[1] == "int" else add_k(1.5)
print(json.dumps({"value": value, "hits": sum(add_k.stats.cache_hits.values())}))
"""


def test_two_processes_compiling_two_signatures_at_once_keep_each_its_own_code(
    tmp_path: Path,
) -> None:
    """numba numbers a function's data files by arrival (``.1.nbc``): two processes compiling two
    signatures at once could both write ``.1.nbc`` and serve one signature the other's code. The
    files are named by a digest of the signature, so both stay right, here and in later runs."""
    _package(tmp_path)
    base = {k: v for k, v in os.environ.items() if k not in ("EDLC_NO_JIT", "NUMBA_CACHE_DIR")}
    base |= {"PYTHONPATH": str(tmp_path), "PYTHONDONTWRITEBYTECODE": "1"}

    def start(kind: str) -> subprocess.Popen[str]:
        return subprocess.Popen([sys.executable, "-c", RUN_TWO, kind], cwd=tmp_path, env=base,
                                stdout=subprocess.PIPE, text=True)  # fmt: skip

    for _ in range(2):  # at once (both compile), then again (both load from the cache)
        runs = [start("int"), start("float")]
        got = [json.loads(p.communicate(timeout=300)[0].strip().splitlines()[-1]) for p in runs]
        assert [g["value"] for g in got] == [2, 2.5]
    assert all(g["hits"] >= 0 for g in got)
    files = sorted(p.name for p in tmp_path.rglob("kern.add_k-*.nbc"))
    assert len(files) == 2 and all(len(name.split(".")[-2]) == 16 for name in files), files
