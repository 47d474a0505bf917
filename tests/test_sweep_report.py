"""Tests of fapa.sweep.report and fapa.sweep.outcomes: the tolerated push of a case and its cell."""

from fapa.sweep import RUN_OUTCOMES, cell, summarize, summary_markdown, survived


def _rows(outcomes: dict[float, str], case_id: str = "c1", azimuth: float = 0.0) -> list[dict]:
    return [
        {
            "case_id": case_id,
            "scene": "empty",
            "plant": "template",
            "adapt": "none",
            "dir_x": 1.0 if azimuth == 0.0 else 0.0,
            "dir_y": 0.0 if azimuth == 0.0 else 1.0,
            "dir_z": 0.0,
            "azimuth_deg": azimuth,
            "t_push": 4.5,
            "phase": None,
            "phase_step": None,
            "seed": 0,
            "magnitude": m,
            "outcome": o,
            "survived": survived(o),
        }
        for m, o in outcomes.items()
    ]


def test_only_a_completed_run_survives() -> None:
    assert [o for o in RUN_OUTCOMES if survived(o)] == ["completed"]


def test_the_tolerated_push_is_the_largest_magnitude_below_the_first_failure() -> None:
    (c,) = summarize(_rows({8.0: "infeasible", 2.0: "completed", 4.0: "completed"}))
    assert (c.tolerated, c.failed_at, c.failed_outcome, c.runs) == (4.0, 8.0, "infeasible", 3)
    assert c.monotone and cell(c) == "4.00"

    (c,) = summarize(_rows({2.0: "completed", 4.0: "timeout", 8.0: "completed"}))
    assert c.tolerated == 2.0 and not c.monotone and cell(c) == "2.00 † *"

    (c,) = summarize(_rows({2.0: "fell"}))
    assert c.tolerated is None and cell(c) == "< 2.00"
    (c,) = summarize(_rows({2.0: "completed", 16.0: "completed"}))
    assert c.failed_at is None and cell(c) == "≥ 16.00"


def test_the_summary_counts_outcomes_and_gives_the_mean_and_smallest_per_mode() -> None:
    rows = _rows({2.0: "completed", 4.0: "infeasible"}) + _rows(
        {2.0: "completed", 4.0: "completed"}, case_id="c2", azimuth=90.0
    )
    md = summary_markdown(summarize(rows), rows, "title")
    assert md.startswith("# Push-recovery sweep: title")
    assert "4 runs, 2 cases; outcomes: completed 3, infeasible 1, fell 0" in md
    assert "| 0.0 | (+1.000, +0.000, +0.000) | 2.00 |" in md
    assert "| 90.0 | (+0.000, +1.000, +0.000) | ≥ 4.00 |" in md
    assert "| mean / min | | 3.00 / 2.00 |" in md


def test_replanning_off_is_its_own_column() -> None:
    on = _rows({2.0: "completed", 4.0: "infeasible"})
    off = [
        {**r, "case_id": "c2", "adapt": "f-fapa", "replan": False}
        for r in _rows({2.0: "infeasible"})
    ]
    on = [{**r, "adapt": "f-fapa", "replan": True} for r in on]
    md = summary_markdown(summarize(on + off), on + off, "title")
    assert "| azimuth [°] | direction | f-fapa | f-fapa, no replan |" in md
    assert "| 0.0 | (+1.000, +0.000, +0.000) | 2.00 | < 2.00 |" in md
