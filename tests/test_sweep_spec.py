"""Tests of fapa.sweep.spec and the checks of fapa.sweep.cases: a bad spec exits 2 naming the field."""

import pytest
from sweeps import SMALL, spec_file

from fapa.cli import main
from fapa.errors import InputError
from fapa.sweep import parse_spec


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (SMALL.replace('["empty"]', '["empty", "moon"]'), "scenes[1]: unknown scene 'moon'"),
        (
            SMALL.replace("bisection = { lo = 0.0, hi = 16.0, tol = 4.0 }", "magnitudes = [2, -1]"),
            "magnitudes[1]: must be in [0, 1e+06]",
        ),
        (SMALL + "colour = 'red'\n", "unknown field(s) 'colour'"),
        (SMALL.replace("tol = 4.0", "tol = 4.0, step = 1"), "bisection: unknown field(s) 'step'"),
        (SMALL.replace("hi = 16.0", "hi = -1.0"), "bisection.hi: must be in [0, 1e+06]"),
        (SMALL.replace("times = [4.5]", "times = [20.0]"), "times[0]: a push at 20 s"),
        (SMALL + "plants = ['robby']\n", "plants[0]: unknown plant 'robby'"),
        (SMALL + "adapt = ['none', 'magic']\n", "adapt[1]: unknown adaptation 'magic'"),
        (
            SMALL.replace("times = [4.5]", "phases = [0.5]\nphase_step = 99"),
            "phase_step: scene 'empty' has footsteps 1..",
        ),
        (SMALL.replace("directions = [", "directions = [[0, 0, 0], "), "directions[0]: "),
        (SMALL + "seeds = [0, 1]\n", "seeds: with jitter = 0"),
        (SMALL + "replan = [true, true]\n", "replan: expected true, false or a list"),
        (SMALL + "replan = 'yes'\n", "replan: expected true, false or a list"),
        ("scenes = [", "not valid TOML"),
    ],
)
def test_a_bad_spec_exits_2_naming_the_field_before_anything_runs(tmp_path, capsys, text, message):
    spec = spec_file(tmp_path, text)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert not out.exists()


def test_a_sweep_over_max_runs_is_refused_with_its_cost_unless_the_spec_allows_it():
    import pytest

    from fapa.errors import InputError
    from fapa.sweep import parse_spec

    data = {"scenes": ["empty"], "directions": 360, "times": [4.5], "magnitudes": list(range(100))}
    with pytest.raises(InputError, match=r"up to 36000 runs .* set max_runs = 36000 .*CPU-hours"):
        parse_spec(data)
    assert len(parse_spec({**data, "max_runs": 36000}).directions) == 360


def test_a_bisection_is_bounded_to_30_halvings():
    import pytest

    from fapa.errors import InputError
    from fapa.sweep import parse_spec

    base = {"scenes": ["empty"], "directions": 1, "times": [4.5]}
    ok = parse_spec({**base, "bisection": {"lo": 0.0, "hi": 1024.0, "tol": 1024.0 / 2**30}})
    assert ok.bisection is not None and ok.bisection.max_runs == 32
    with pytest.raises(InputError, match="bisection.tol: must be >="):
        parse_spec({**base, "bisection": {"lo": 0.0, "hi": 1024.0, "tol": 0.99 * 1024.0 / 2**30}})


def test_worlds_expand_into_generated_world_scenes():
    spec = parse_spec(
        {
            "worlds": [
                {"kind": "stairs-up", "seeds": [3, 5]},
                {"kind": "stepping-stones", "count": 2},
            ],
            "directions": 2,
            "times": [4.5],
            "magnitudes": [1.0],
        }
    )
    assert spec.scenes == (
        "world:stairs-up:3",
        "world:stairs-up:5",
        "world:stepping-stones:0",
        "world:stepping-stones:1",
    )


@pytest.mark.parametrize(
    ("worlds", "match"),
    [
        ({"kind": "nope", "count": 1}, "unknown 'nope'"),
        ({"kind": "stairs-up"}, "seeds = \\[...\\] or count = N"),
        ({"kind": "stairs-up", "count": 0}, "count"),
        ({"kind": "stairs-up", "seeds": [-1]}, "seeds"),
    ],
)
def test_bad_worlds_are_refused(worlds, match):
    with pytest.raises(InputError, match=match):
        parse_spec({"worlds": worlds, "directions": 2, "times": [4.5], "magnitudes": [1.0]})
