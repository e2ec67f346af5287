"""``edlc deploy`` and ``edlc registry`` through the real app (CliRunner)."""

from __future__ import annotations

import json

import pytest
from lifecycle_helpers import dp_teacher, sha
from typer.testing import CliRunner

from edlc.cli.app import app
from edlc.lifecycle.registry import Registry
from edlc.lifecycle.registry.model import RunRef


@pytest.fixture
def root(tmp_path):
    return tmp_path / "reg"


def edlc(root, *args, env=None):
    result = CliRunner().invoke(app, [*args, "--registry", str(root)], env=env)
    return result


def error_line(result) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ")
    return lines[0]


def filled(root) -> Registry:
    reg = Registry(root)
    reg.register("dp", dp_teacher(0))
    for v in (2, 3):
        reg.register(
            "dp",
            dp_teacher(v),
            parent=v - 1,
            runs=[RunRef(f"runs/{v}.mcap", sha(bytes([v])), (0, 99 * v))],
        )
    return reg


def test_init_teacher_then_list_show_and_load(root):
    r = edlc(root, "registry", "init-teacher", "dp", "--kind", "dp", "--scenario", "small")
    assert r.exit_code == 0, r.output
    assert r.stdout.splitlines()[0].startswith("registered dp@1 (dp teacher for scenario small")
    assert r.stdout.splitlines()[1] == "deployed dp@1 (was none)"
    r = edlc(
        root,
        "registry",
        "init-teacher",
        "orc",
        "--kind",
        "oracle",
        "-s",
        "small",
        "--seed",
        "4",
        "--no-deploy",
    )
    assert r.exit_code == 0 and "deployed" not in r.stdout
    listing = json.loads(edlc(root, "registry", "list", "--json").stdout)
    assert [(t["name"], t["kind"], t["versions"], t["aliases"]) for t in listing["teachers"]] == [
        ("dp", "dp", [1], {"deployed": 1}),
        ("orc", "oracle", [1], {}),
    ]
    text = edlc(root, "registry", "list").stdout.splitlines()
    assert text[0].split() == ["NAME", "KIND", "VERSIONS", "LATEST", "ALIASES"]
    assert text[1].split() == ["dp", "dp", "1", "1", "deployed->1"]
    shown = json.loads(edlc(root, "registry", "show", "orc@1", "--json").stdout)
    assert shown["trainer"]["seed"] == 4 and shown["trainer"]["scenario"] == "small"
    assert shown["aliases"] == []
    # the registered teacher is the one a run of that scenario starts with
    from edlc.lifecycle.bootstrap import initial_teacher
    from edlc.sim.scenario.presets import preset

    built, _ = initial_teacher("dp", preset("small"), name="dp")
    assert Registry(root).load_teacher("dp@deployed").plan().digest() == built.plan().digest()
    r = edlc(root, "registry", "init-teacher", "dp", "--kind", "dp", "--scenario", "small")
    assert r.exit_code == 1 and "already exists" in error_line(r)
    r = edlc(root, "registry", "init-teacher", "x", "--kind", "wizard", "--scenario", "small")
    assert r.exit_code == 1 and "unknown teacher kind 'wizard'" in error_line(r)


def test_deploy_and_rollback(root):
    filled(root)
    r = edlc(root, "deploy", "dp@2")
    assert (r.exit_code, r.stdout) == (0, "deployed dp@2 (was none)\n")
    assert edlc(root, "deploy", "dp").stdout == "deployed dp@3 (was dp@2)\n"  # latest
    assert edlc(root, "deploy", "dp@3").stdout == "deployed dp@3 (unchanged)\n"
    assert edlc(root, "deploy", "dp@1", "--alias", "candidate").stdout == (
        "set dp@1 as candidate (was none)\n"
    )
    assert edlc(root, "deploy", "dp@candidate").stdout == "deployed dp@1 (was dp@3)\n"
    r = edlc(root, "deploy", "dp", "--rollback")
    assert (r.exit_code, r.stdout) == (0, "rolled back dp to dp@3 (was dp@1)\n")
    moved = json.loads(edlc(root, "deploy", "dp", "--rollback", "--json").stdout)
    assert moved == {
        "name": "dp",
        "alias": "deployed",
        "version": 2,
        "previous": 3,
        "action": "rollback",
        "changed": True,
    }
    r = edlc(root, "deploy", "dp", "--rollback")
    assert r.exit_code == 1
    assert error_line(r) == (
        "error: dp: alias 'deployed' has no earlier target to roll back to "
        "(dp@2 is the first version it pointed at)"
    )
    assert edlc(root, "deploy", "dp@2", "--rollback").exit_code == 2  # usage error
    history = edlc(root, "registry", "history", "dp", "--alias", "deployed").stdout.splitlines()
    assert [h.split()[1:5] for h in history] == [
        ["deploy", "deployed", "none", "->"],
        ["deploy", "deployed", "2", "->"],
        ["deploy", "deployed", "3", "->"],
        ["rollback", "deployed", "1", "->"],
        ["rollback", "deployed", "3", "->"],
    ]


def test_errors_are_one_line_listing_what_exists(root):
    reg = filled(root)
    reg.deploy("dp", 2)
    cases = {
        ("deploy", "dpx@2"): f"error: unknown teacher 'dpx' (registry {root} has: dp)",
        ("deploy", "dp@7"): "error: dp has no version 7 (versions: 1-3; aliases: deployed->2)",
        ("registry", "show", "dp@prod"): (
            "error: dp has no version or alias 'prod' (versions: 1-3; aliases: deployed->2)"
        ),
        ("registry", "lineage", "nope@1"): (
            f"error: unknown teacher 'nope' (registry {root} has: dp)"
        ),
        ("deploy", "dp@"): (
            "error: bad teacher spec 'dp@': expected NAME or NAME@REF (REF: a version number, "
            "'latest' or an alias), e.g. dp@3, dp@deployed"
        ),
    }
    for args, message in cases.items():
        r = edlc(root, *args)
        assert r.exit_code == 1, (args, r.output)
        assert error_line(r) == message
        assert "Traceback" not in r.output
    assert Registry(root).aliases("dp") == {"deployed": 2}  # nothing moved


def test_show_and_lineage(root):
    reg = filled(root)
    reg.deploy("dp", 3)
    text = edlc(root, "registry", "show", "dp").stdout  # NAME alone: the deployed version
    assert text.splitlines()[0] == "dp@3  (kind dp; deployed)"
    assert "  parent    dp@2" in text
    assert f"    runs/3.mcap  sha256 {sha(bytes([3]))}  ticks 0-297" in text
    manifest = json.loads(edlc(root, "registry", "show", "dp@2", "--json").stdout)
    assert manifest["version"] == 2 and manifest["parent"] == 1
    assert manifest["digest"] == reg.get("dp", 2).digest
    chain = json.loads(edlc(root, "registry", "lineage", "dp@3", "--json").stdout)["chain"]
    assert [(c["version"], c["parent"]) for c in chain] == [(1, None), (2, 1), (3, 2)]
    assert [[r["sha256"] for r in c["runs"]] for c in chain] == [
        [],
        [sha(bytes([2]))],
        [sha(bytes([3]))],
    ]
    lines = edlc(root, "registry", "lineage", "dp@2").stdout.splitlines()
    assert lines[0].startswith("dp@1  root  digest ")
    assert lines[1].startswith("dp@2  parent dp@1  digest ")
    assert lines[2] == f"    run runs/2.mcap  sha256 {sha(bytes([2]))}  ticks 0-198"


def test_registry_location_from_the_environment(tmp_path):
    root = tmp_path / "env-reg"
    filled(root)
    r = CliRunner().invoke(app, ["registry", "list", "--json"], env={"EDLC_REGISTRY": str(root)})
    assert r.exit_code == 0
    assert json.loads(r.stdout)["registry"] == str(root)
    r = CliRunner().invoke(app, ["registry", "list"], env={"EDLC_REGISTRY": str(tmp_path / "no")})
    assert r.exit_code == 0 and "has no teachers" in r.stdout


def test_init_teacher_version_runs_exactly_like_the_builtin_teacher(root):
    experiment = pytest.importorskip("edlc.experiment")
    from edlc.sim.scenario.presets import preset

    assert edlc(root, "registry", "init-teacher", "dp", "-k", "dp", "-s", "small").exit_code == 0
    sc = preset("small").with_overrides({"episodes": 2})
    results = [
        experiment.run(
            experiment.RunConfig(scenario=sc, teachers=(spec,)), None, registry=Registry(root)
        )
        for spec in ("dp", "dp@deployed")
    ]
    assert results[0].rewards("dp") == results[1].rewards(results[1].teacher_names[0])
