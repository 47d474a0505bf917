"""Tests of fapa.sweep.cases: expansion of directions, phases, seeds and settle; run identity."""

import math

from fapa.sweep import expand_cases, parse_spec


def test_directions_phases_seeds_and_settle_expand_into_cases():
    base = {"scenes": ["empty"], "magnitudes": [1.0]}
    cases = expand_cases(parse_spec({**base, "directions": 16, "times": [4.5]}))
    assert [round(c.azimuth_deg, 6) for c in cases] == [22.5 * k for k in range(16)]
    assert all(math.isclose(math.hypot(*c.direction), 1.0) for c in cases)

    phased = expand_cases(
        parse_spec({**base, "directions": 1, "phases": [0.0, 0.25, 0.5], "phase_step": 4})
    )
    assert [c.t_push for c in phased] == [4.0, 4.25, 4.5]  # t_s^4 = 4 s, step of 1 s

    seeded = expand_cases(
        parse_spec({**base, "directions": 1, "times": [4.5], "seeds": [0, 1, 2], "jitter": 0.05})
    )
    offsets = [c.t_push - 4.5 for c in seeded]
    assert offsets[0] == 0.0 and all(0 < abs(o) <= 0.05 for o in offsets[1:])
    assert len({c.case_id for c in seeded}) == 3

    whole = expand_cases(parse_spec({**base, "directions": 1, "times": [4.5], "settle": False}))
    assert whole[0].stop_time is None
    late = expand_cases(parse_spec({**base, "directions": 1, "times": [14.0]}))
    assert late[0].stop_time is None  # 14.01 + 3 is past the plan's end (15.4 s)


def test_run_ids_are_stable_and_differ_by_case_and_magnitude():
    spec = parse_spec({"scenes": ["empty"], "directions": 2, "times": [4.5], "magnitudes": [1.0]})
    a, b = expand_cases(spec)
    again = expand_cases(spec)[0]
    assert a.run_id(1.0) == again.run_id(1.0) and a.case_id == again.case_id
    assert len({a.run_id(1.0), a.run_id(2.0), b.run_id(1.0)}) == 3
    assert a.config(2.0).pushes[0].magnitude == 2.0 and a.config(2.0).duration == 7.51


def test_replanning_on_and_off_are_cases_of_the_adapting_modes_only():
    base = {"scenes": ["empty"], "directions": 1, "times": [4.5], "magnitudes": [1.0]}
    cases = expand_cases(parse_spec({**base, "adapt": ["none", "f-fapa"], "replan": [True, False]}))
    assert [(c.adapt, c.replan) for c in cases] == [
        ("none", True),
        ("f-fapa", True),
        ("f-fapa", False),
    ]
    assert [c.label for c in cases] == ["none", "f-fapa", "f-fapa, no replan"]
    assert [c.config(1.0).replan for c in cases] == [True, True, False]
    on, off = cases[1], cases[2]
    assert on.case_id != off.case_id
    # replanning on is the default: the ids of runs recorded before the field existed hold
    default = expand_cases(parse_spec({**base, "adapt": ["f-fapa"]}))
    assert default[0].case_id == on.case_id
