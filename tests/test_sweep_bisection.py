"""Tests of fapa.sweep.bisection: convergence on a known threshold, replay from any prefix."""

from sweeps import fake_threshold

from fapa.sweep import Bisection, bisection_state, parse_spec, run_sweep


def test_bisection_converges_on_a_known_threshold_within_the_tolerance(tmp_path):
    spec = parse_spec(
        {
            "scenes": ["empty"],
            "directions": [[1, 0, 0]],
            "times": [4.5],
            "bisection": {"lo": 0.0, "hi": 40.0, "tol": 0.25},
        }
    )
    result = run_sweep(spec, tmp_path / "out", workers=1, runner=fake_threshold)
    (case,) = result.cases
    assert case.tolerated is not None and case.failed_at is not None
    assert case.tolerated < 7.3 <= case.failed_at
    assert case.failed_at - case.tolerated <= 0.25
    assert case.runs == result.new_runs == Bisection(0.0, 40.0, 0.25).max_runs == 10


def test_a_bisection_replays_the_same_sequence_from_any_prefix_of_its_runs():
    b = Bisection(0.0, 40.0, 0.25)
    known: dict[float, bool] = {}
    sequence = []
    while (m := bisection_state(b, known).next) is not None:
        sequence.append(m)
        known[m] = m < 7.3
    for k in range(len(sequence)):
        prefix = {m: known[m] for m in sequence[:k]}
        assert bisection_state(b, prefix).next == sequence[k]
        assert bisection_state(b, prefix).remaining >= len(sequence) - k
    final = bisection_state(b, known)
    assert final.next is None and final.lo < 7.3 <= final.hi
    assert bisection_state(b, {0.0: False}).next is None  # lo fails: nothing tolerated
    assert bisection_state(b, {0.0: True, 40.0: True}).lo == 40.0
