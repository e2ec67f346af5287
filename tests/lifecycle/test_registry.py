"""The registry API: numbering, refs and specs, immutability, aliases, rollback, lineage."""

from __future__ import annotations

import json
import os
import stat

import pytest
from hypothesis import given
from hypothesis import strategies as st
from lifecycle_helpers import dp_teacher, oracle_teacher, sha

from edlc.errors import EdlcError
from edlc.lifecycle.registry import Registry, open_registry, registry_root
from edlc.lifecycle.registry.model import (
    ImmutableVersionError,
    RegistryCorruptError,
    RegistryError,
    RollbackError,
    RunRef,
    SpecError,
    UnknownTeacherError,
    UnknownVersionError,
    format_versions,
    json_safe,
    parse_spec,
)
from edlc.lifecycle.registry.store import make_temp_dir, publish_dir
from edlc.teachers.artifacts import teacher_to_artifact


@pytest.fixture
def reg(tmp_path):
    return Registry(tmp_path / "reg", created_by="tests")


def three_dp(reg):
    return [reg.register("dp", dp_teacher(0, episodes=e)) for e in range(3)]


def test_versions_are_numbered_per_name_and_resolved_by_ref(reg):
    v = three_dp(reg)
    o = reg.register("oracle", oracle_teacher())
    assert [i.version for i in v] == [1, 2, 3] and o.version == 1
    assert reg.names() == ["dp", "oracle"]
    assert reg.version_numbers("dp") == [1, 2, 3]
    assert [i.spec for i in reg.versions("dp")] == ["dp@1", "dp@2", "dp@3"]
    assert reg.get("dp", 2) == v[1]
    assert reg.get("dp", "2") == v[1]
    assert reg.get("dp", "latest") == v[2]
    assert reg.resolve("dp@1") == v[0]
    assert reg.resolve("dp") == v[2]  # no deployed alias: the latest
    reg.deploy("dp", 2)
    assert reg.resolve("dp") == v[1]  # deployed wins
    assert reg.resolve("dp@deployed") == v[1]
    assert reg.resolve("dp@latest") == v[2]


def test_load_teacher_gives_the_registered_teacher(reg):
    teacher = dp_teacher(7, episodes=2, pending=4)
    info = reg.register("dp", teacher)
    loaded, got = reg.load("dp@1")
    assert got == info
    assert loaded.plan().digest() == teacher.plan().digest()
    assert loaded.registry_version == "dp@1" and loaded.registry_digest == info.digest
    assert reg.load_teacher("dp").state_dict().keys() == teacher.state_dict().keys()
    assert open_registry(reg) is reg
    assert open_registry(reg.root).load_teacher("dp@1").plan().digest() == teacher.plan().digest()


def test_manifest_records_everything_and_digest_is_the_artifact_sha(reg, tmp_path):
    run_file = tmp_path / "run.mcap"
    run_file.write_bytes(b"recorded run")
    teacher = dp_teacher(1)
    data, _ = teacher_to_artifact(teacher)
    reg.register("dp", teacher)
    info = reg.register(
        "dp",
        dp_teacher(1, episodes=1),
        parent="latest",
        trainer={"method": "retrain", "lr": 0.5},
        runs=[RunRef.from_file(run_file, (0, 499))],
        metrics={"error": float("inf"), "n": 3},
    )
    manifest = json.loads((info.path / "manifest.json").read_text())
    assert manifest["parent"] == 1 and manifest["version"] == 2 and manifest["kind"] == "dp"
    assert manifest["trainer"] == {"method": "retrain", "lr": 0.5}
    assert manifest["runs"] == [
        {"path": str(run_file), "sha256": sha(b"recorded run"), "tick_range": [0, 499]}
    ]
    assert manifest["metrics"] == {"error": "inf", "n": 3}  # strict JSON
    assert manifest["edlc_version"] and manifest["created_by"] == "tests" and manifest["created"]
    assert manifest["digest"] == sha((info.path / "artifact.npz").read_bytes())
    assert reg.get("dp", 1).digest == sha(data)


def test_identical_content_makes_a_new_version_marked_same_content(reg):
    first = reg.register("dp", dp_teacher(2))
    again = reg.register("dp", dp_teacher(2), parent=1, trainer={"method": "noop"})
    other = reg.register("dp", dp_teacher(3))
    assert again.version == 2 and again.digest == first.digest
    assert again.same_content_as == 1 and first.same_content_as is None
    assert other.same_content_as is None


def test_versions_are_immutable(reg):
    info = three_dp(reg)[0]
    for f in ("artifact.npz", "manifest.json"):
        assert stat.S_IMODE(os.stat(info.path / f).st_mode) == 0o444
        if os.geteuid() != 0:  # root ignores file modes
            with pytest.raises(PermissionError):
                (info.path / f).write_bytes(b"x")
    before = {f.name: f.read_bytes() for f in info.path.iterdir()}
    tmp = make_temp_dir(info.path.parent, "1")
    (tmp / "artifact.npz").write_bytes(b"overwrite attempt")
    with pytest.raises(ImmutableVersionError, match="immutable"):
        publish_dir(tmp, info.path)
    assert {f.name: f.read_bytes() for f in info.path.iterdir()} == before
    # a version changed behind the registry's back is detected on every load
    os.chmod(info.path / "artifact.npz", 0o644)
    (info.path / "artifact.npz").write_bytes(teacher_to_artifact(dp_teacher(9))[0])
    with pytest.raises(RegistryCorruptError, match="does not match its digest"):
        reg.load_teacher("dp@1")
    assert reg.load_teacher("dp@2")  # the others are untouched


def test_a_name_keeps_its_kind(reg):
    reg.register("dp", dp_teacher(0))
    with pytest.raises(RegistryError, match=r"holds 'dp' teachers.*refusing a 'oracle'"):
        reg.register("dp", oracle_teacher())
    assert reg.version_numbers("dp") == [1]


def test_alias_moves_and_rollback_walk_back(reg):
    three_dp(reg)
    moves = [reg.deploy("dp", v) for v in (1, 2, 3)]
    assert [(m.previous, m.version) for m in moves] == [(None, 1), (1, 2), (2, 3)]
    assert moves[2].describe() == "deployed dp@3 (was dp@2)"
    assert reg.aliases("dp") == {"deployed": 3}
    back = reg.rollback("dp")
    assert (back.previous, back.version) == (3, 2)
    assert back.describe() == "rolled back dp to dp@2 (was dp@3)"
    assert reg.rollback("dp").version == 1
    with pytest.raises(RollbackError, match=r"no earlier target.*dp@1 is the first"):
        reg.rollback("dp")
    assert reg.aliases("dp") == {"deployed": 1}
    reg.deploy("dp", 3)
    assert reg.rollback("dp").version == 1  # the stack: 3 was deployed over 1
    log = reg.history("dp")
    assert [(m["action"], m["from"], m["to"]) for m in log] == [
        ("deploy", None, 1),
        ("deploy", 1, 2),
        ("deploy", 2, 3),
        ("rollback", 3, 2),
        ("rollback", 2, 1),
        ("deploy", 1, 3),
        ("rollback", 3, 1),
    ]


def test_aliases_are_independent_and_no_op_moves_are_not_logged(reg):
    three_dp(reg)
    reg.deploy("dp", 1)
    reg.set_alias("dp", "candidate", 3)
    same = reg.deploy("dp", 1)
    assert not same.changed and same.describe() == "deployed dp@1 (unchanged)"
    assert reg.deploy("dp", "candidate").version == 3  # deploy what the candidate names
    assert reg.aliases("dp") == {"candidate": 3, "deployed": 3}
    assert reg.rollback("dp").version == 1
    assert reg.aliases("dp")["candidate"] == 3
    assert len(reg.history("dp", "deployed")) == 3 and len(reg.history("dp", "candidate")) == 1
    with pytest.raises(RollbackError, match=r"candidate.*no earlier target"):
        reg.rollback("dp", "candidate")
    with pytest.raises(RollbackError, match="no alias 'prod'"):
        reg.rollback("dp", "prod")


def test_rollback_without_any_deploy_is_a_clear_error(reg):
    reg.register("dp", dp_teacher(0))
    with pytest.raises(RollbackError) as info:
        reg.rollback("dp")
    assert str(info.value) == (
        "dp has no alias 'deployed' to roll back (versions: 1; aliases: none)"
    )


def test_lineage_lists_the_exact_runs_from_the_root(reg):
    runs = {
        v: [
            RunRef(f"runs/r{v}-{k}.mcap", sha(f"{v}{k}".encode()), (10 * k, 10 * k + 9))
            for k in range(v)
        ]
        for v in range(1, 5)
    }
    reg.register("dp", dp_teacher(0))  # 1: root
    reg.register("dp", dp_teacher(1), parent=1, runs=runs[2])  # 2 <- 1
    reg.register("dp", dp_teacher(2), parent=2, runs=runs[3])  # 3 <- 2
    reg.register("dp", dp_teacher(3), parent=1, runs=runs[4])  # 4 <- 1 (a branch)
    chain = reg.lineage("dp", 3)
    assert [i.version for i in chain] == [1, 2, 3]
    assert [list(i.runs) for i in chain] == [[], runs[2], runs[3]]
    assert chain[2].runs[1].sha256 == sha(b"31") and chain[2].runs[1].tick_range == (10, 19)
    assert [i.version for i in reg.lineage("dp", "latest")] == [1, 4]
    assert [i.version for i in reg.lineage("dp", 1)] == [1]
    with pytest.raises(UnknownVersionError):
        reg.register("dp", dp_teacher(4), parent=9)
    assert reg.version_numbers("dp") == [1, 2, 3, 4]


def test_error_messages_list_what_exists(reg):
    with pytest.raises(UnknownTeacherError) as info:
        reg.get("dp")
    assert str(info.value) == f"unknown teacher 'dp' (registry {reg.root} is empty)"
    three_dp(reg)
    reg.register("oracle", oracle_teacher())
    reg.deploy("dp", 2)
    cases = {
        ("dpx", 1): f"unknown teacher 'dpx' (registry {reg.root} has: dp, oracle)",
        ("dp", 7): "dp has no version 7 (versions: 1-3; aliases: deployed->2)",
        ("dp", "prod"): "dp has no version or alias 'prod' (versions: 1-3; aliases: deployed->2)",
    }
    for (name, ref), message in cases.items():
        with pytest.raises(EdlcError) as info:
            reg.get(name, ref)
        assert str(info.value) == message
    for bad in ("dp@", "@3", "dp@3@4", "d p", "", "dp@-1", "3dp"):
        with pytest.raises(SpecError, match="bad teacher spec"):
            reg.resolve(bad)
    with pytest.raises(SpecError, match="bad alias"):
        reg.set_alias("dp", "latest", 1)
    with pytest.raises(SpecError, match="bad teacher name"):
        reg.register("no/slash", dp_teacher(0))


def test_leftover_temp_entries_are_invisible_and_cleaned(reg):
    reg.register("dp", dp_teacher(0))
    vdir = reg.root / "teachers" / "dp" / "versions"
    junk = make_temp_dir(vdir, "2")
    (junk / "artifact.npz").write_bytes(b"half")
    (reg.root / "teachers" / "ghost" / "versions").mkdir(parents=True)
    assert reg.version_numbers("dp") == [1] and reg.names() == ["dp"]
    assert reg.register("dp", dp_teacher(1)).version == 2
    assert not junk.exists()


def test_registry_root_from_path_env_or_default(tmp_path, monkeypatch):
    monkeypatch.delenv("EDLC_REGISTRY", raising=False)
    assert str(registry_root()) == ".edlc/registry"
    monkeypatch.setenv("EDLC_REGISTRY", str(tmp_path / "env"))
    assert registry_root() == tmp_path / "env"
    assert Registry().root == tmp_path / "env"
    assert registry_root(tmp_path / "given") == tmp_path / "given"
    assert Registry().names() == []  # a missing registry reads as empty, creates nothing
    assert not (tmp_path / "env").exists()


names = st.from_regex(r"[A-Za-z][A-Za-z0-9_.-]{0,10}", fullmatch=True)


@given(name=names, ref=st.one_of(st.none(), st.integers(0, 10**6), names, st.just("latest")))
def test_parse_spec_round_trips(name, ref):
    spec = name if ref is None else f"{name}@{ref}"
    want = ref if not (isinstance(ref, str) and ref.isdigit()) else int(ref)
    assert parse_spec(spec) == (name, want)


@given(st.sets(st.integers(1, 60)))
def test_format_versions_is_exact(versions):
    text = format_versions(versions)
    got = set()
    if versions:
        for part in text.split(", "):
            a, _, b = part.partition("-")
            got |= set(range(int(a), int(b or a) + 1))
    else:
        assert text == "none"
    assert got == versions


def test_json_safe_and_run_refs():
    import numpy as np

    assert json_safe({"a": np.float64("nan"), "b": (1, np.int32(2)), 3: -np.inf}) == {
        "a": "nan",
        "b": [1, 2],
        "3": "-inf",
    }
    with pytest.raises(SpecError):
        json_safe({"x": object()})
    with pytest.raises(SpecError, match="64 hex"):
        RunRef("r.mcap", "abc", (0, 1))
    with pytest.raises(SpecError, match="0 <= a <= b"):
        RunRef("r.mcap", "a" * 64, (5, 1))
    assert RunRef.coerce({"path": "r", "sha256": "A" * 64, "tick_range": [1, 2]}).sha256 == "a" * 64
