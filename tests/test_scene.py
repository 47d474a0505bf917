import pytest
from helpers import walk_scene

from fapa.errors import SceneError
from fapa.scene import available_scenes, load_scene


def test_the_three_paper_scenes_are_shipped_and_described():
    names = dict(available_scenes())
    assert {"empty", "two-patches", "stairs"} <= set(names)
    assert all(names[n] for n in names)


def test_the_scenes_have_the_papers_patches(scenes):
    world, _ = scenes["empty"]
    assert len(world.patches) == 1
    world, plan = scenes["two-patches"]
    assert sorted(round(p.z, 3) for p in world.patches) == [0.0, 0.06]
    assert plan.steps[5].z == pytest.approx(0.06) and plan.steps[4].z == 0.0
    world, plan = scenes["stairs"]
    heights = [p.z for p in world.patches]
    assert len(heights) == 7 and heights == sorted(heights)
    assert plan.steps[-1].z == pytest.approx(0.3)


def test_an_unknown_scene_lists_the_scenes_that_exist():
    with pytest.raises(SceneError, match="available: .*empty.*stairs"):
        load_scene("no-such-scene")


def _write(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


GOOD_PLAN = walk_scene(1.0)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[[blocks]]\nx=0\ny=0\nlx=0\nly=1\nz=0\n" + GOOD_PLAN,
            r"bad.toml blocks\[0\].lx: must be in \(0, 2000\]",
        ),
        ("[[blocks]]\nx=0\ny=0\nlx=1\nly=1\n" + GOOD_PLAN, r"blocks\[0\]: missing field 'z'"),
        (
            "[[blocks]]\nx=0\ny=0\nlx=1\nly=1\nz='a'\n" + GOOD_PLAN,
            r"blocks\[0\].z: expected a finite number",
        ),
        (
            "[[blocks]]\nx=0\ny=0\nlx=1\nly=1\nz=0\nheight=2\n" + GOOD_PLAN,
            r"unknown field\(s\) 'height'",
        ),
        ("[[blocks]]\nx=0\ny=0\nlx=1\nly=1\nz=0\n", "missing \\[plan\\]"),
        ("x = [", "not valid TOML"),
        (
            "[[blocks]]\nx=0\ny=0\nlx=4\nly=2\nz=0\n" + GOOD_PLAN.replace("0.25", "-1"),
            "step_length",
        ),
        (
            "[[blocks]]\nx=0\ny=0\nlx=4\nly=2\nz=0\n" + GOOD_PLAN.replace('"walk"', '"spiral"'),
            "generator",
        ),
    ],
)
def test_a_malformed_scene_names_the_file_the_field_and_the_problem(
    tmp_path, template, text, message
):
    with pytest.raises(SceneError, match=message):
        load_scene(_write(tmp_path, text)).build(template)


def test_a_plan_off_the_terrain_is_refused_naming_the_footstep(tmp_path, template):
    from fapa.errors import PlanError

    text = "[[blocks]]\nx=0\ny=0\nlx=1.0\nly=2\nz=0\n" + GOOD_PLAN.replace(
        "[1.0, 0.0]", "[2.0, 0.0]"
    )
    with pytest.raises(PlanError, match="footstep .* not on any patch"):
        load_scene(_write(tmp_path, text)).build(template)


def test_explicit_footsteps_take_their_height_from_the_terrain(tmp_path, template):
    text = "[[blocks]]\nx=0\ny=0\nlx=2\nly=2\nz=0.1\n[plan]\n" + "".join(
        f"[[plan.footsteps]]\nx={x}\ny={y}\nt_ds={d}\nt_ss={s}\nside='{side}'\n"
        for x, y, d, s, side in [
            (0.0, 0.1, 0.0, 0.0, "left"),
            (0.0, -0.1, 0.4, 0.6, "right"),
            (0.2, 0.1, 0.4, 0.6, "left"),
            (0.2, -0.1, 0.4, 1.0, "right"),
        ]
    )
    _, plan = load_scene(_write(tmp_path, text)).build(template)
    assert [f.z for f in plan.steps] == [0.1] * 4


LONG_WALK = walk_scene(300.0, block=(150.0, 302.0))


def test_a_plan_over_max_footsteps_is_refused_before_it_is_built_unless_the_scene_allows_it(
    tmp_path, template
):
    path = tmp_path / "long.toml"
    path.write_text(LONG_WALK)
    with pytest.raises(SceneError, match="1203 footsteps.*set max_footsteps = 1203"):
        load_scene(path).build(template)
    path.write_text(LONG_WALK + "max_footsteps = 1203\n")
    _, plan = load_scene(path).build(template)
    assert len(plan.steps) == 1203
