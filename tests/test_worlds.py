"""Generated worlds (fapa.worlds) and the ``fapa world`` / ``fapa worlds`` commands."""

from __future__ import annotations

import math
from pathlib import Path
from typing import get_args

import pytest

from fapa.cli import main
from fapa.errors import InputError
from fapa.plan import validate_plan
from fapa.robot import load_robot
from fapa.scene import load_scene
from fapa.worlds import KINDS, KindName, generate, parse_param, write_scene


def test_registry_matches_the_kind_names() -> None:
    assert list(KINDS) == list(get_args(KindName))
    for k in KINDS.values():
        assert set(k.docs) == set(k.defaults)


@pytest.mark.parametrize("kind", list(KINDS))
def test_each_kind_writes_a_scene_the_planner_walks(kind: str, tmp_path: Path) -> None:
    """Seeds 0-2 of every kind: the scene file loads and plans valid for both robots."""
    for seed in range(3):
        path = write_scene(generate(kind, seed), tmp_path / f"{kind}-{seed}.toml")
        scene = load_scene(path)
        assert scene.plan["generator"] == "planner"
        for name in ("template", "talos"):
            robot = load_robot(name)
            world, plan = scene.build(robot)
            validate_plan(plan, world, robot)
            gx, gy = scene.plan["goal"][:2]
            mid = 0.5 * (plan.steps[-1].position + plan.steps[-2].position)
            assert math.hypot(mid[0] - gx, mid[1] - gy) <= 0.1 + 1e-9


@pytest.mark.parametrize("kind", list(KINDS))
def test_seed_draws_the_world_deterministically(kind: str) -> None:
    a, b, c = generate(kind, 5), generate(kind, 5), generate(kind, 6)
    assert a == b
    assert a.blocks != c.blocks
    assert a.to_toml() == b.to_toml()


def test_parameters_change_the_world() -> None:
    base = generate("stairs-up", 0, {"jitter": 0.0, "yaw": 0.0})
    steep = generate("stairs-up", 0, {"jitter": 0.0, "yaw": 0.0, "rise": 0.08, "count": 3})
    assert len(base.blocks) == 5 + 1 and len(steep.blocks) == 3 + 1
    assert max(b.z for b in base.blocks) == pytest.approx(5 * 0.05)
    assert max(b.z for b in steep.blocks) == pytest.approx(3 * 0.08)
    assert base.start == (0.0, 0.0, 0.0) and base.goal[1] == 0.0


def test_unknown_kind_and_parameter_name_the_valid_choices() -> None:
    with pytest.raises(InputError, match="kinds: stairs-up, stairs-down"):
        generate("stairs", 0)
    with pytest.raises(InputError, match="unknown parameter.*ris.*parameters: count, rise"):
        generate("stairs-up", 0, {"ris": 0.1})
    with pytest.raises(InputError, match="NAME=VALUE"):
        parse_param("rise")
    assert parse_param("rise=0.07") == ("rise", 0.07)


def test_a_value_outside_its_parameters_domain_is_refused() -> None:
    with pytest.raises(InputError, match="count must be a positive integer"):
        generate("stairs-up", 0, {"count": 2.5})
    with pytest.raises(InputError, match="jitter must lie in \\[0, 1\\), got 1.0"):
        generate("stairs-up", 0, {"jitter": 1.0})  # a fraction of the nominal
    with pytest.raises(InputError, match="cell must be > 0"):
        generate("random-heights", 0, {"cell": 0.0})
    with pytest.raises(InputError, match="gap must be >= 0"):
        generate("stepping-stones", 0, {"gap": -0.1})
    generate("stepping-stones", 0, {"gap": 3.0, "jitter": 1.2})  # in m, below half the gap


def test_write_is_atomic_and_refuses_a_missing_folder(tmp_path: Path) -> None:
    out = tmp_path / "w.toml"
    out.write_text("old")
    write_scene(generate("stepping-stones", 1), out)
    assert load_scene(out).plan["generator"] == "planner"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.toml"]
    with pytest.raises(InputError, match="does not exist"):
        write_scene(generate("stepping-stones", 1), tmp_path / "missing" / "w.toml")


def test_cli_world_writes_the_file_and_refuses_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.toml"
    code = main(["world", "up-down", "--seed", "4", "--out", str(out), "--param", "count=3"])
    assert code == 0 and out.is_file()
    assert load_scene(out).blocks == generate("up-down", 4, {"count": 3}).blocks
    for argv, needle in (
        (["world", "ramp", "--out", str(out)], "unknown world kind 'ramp'; kinds:"),
        (["world", "up-down", "--out", str(out), "--param", "steps=3"], "parameters: count"),
        (["world", "up-down"], "needs KIND and --out"),
    ):
        capsys.readouterr()
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert needle in err and err.count("\n") == 0


def test_cli_lists_the_kinds(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["worlds"]) == 0
    listing = capsys.readouterr().out
    assert all(k in listing for k in KINDS) and "rise=0.05" in listing
    assert main(["world", "--list"]) == 0
    assert capsys.readouterr().out == listing


def test_world_with_a_gap_wider_than_any_step_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "gap.toml"
    assert main(["world", "stepping-stones", "--out", str(out), "--param", "gap=0.9"]) == 0
    capsys.readouterr()
    code = main(["run", "--scene", str(out), "--plant", "template", "--no-rrd", "--no-push"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("fapa: error: planner:") and err.count("\n") == 0


def test_a_world_scene_name_draws_the_same_world_as_the_file(tmp_path):
    from fapa.robot import load_robot
    from fapa.scene import load_scene

    path = write_scene(generate("stairs-up", 4), tmp_path / "w.toml")
    robot = load_robot("template")
    _, from_file = load_scene(str(path)).build(robot)
    _, by_name = load_scene("world:stairs-up:4").build(robot)
    assert from_file.steps == by_name.steps


@pytest.mark.parametrize(
    ("name", "match"), [("world:nope:1", "unknown world kind"), ("world:stairs-up:x", "KIND:SEED")]
)
def test_a_bad_world_scene_name_is_refused(name, match):
    from fapa.errors import SceneError
    from fapa.scene import load_scene

    with pytest.raises(SceneError, match=match):
        load_scene(name)
