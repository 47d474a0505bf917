import os
from dataclasses import replace
from pathlib import Path

import pytest

from fapa.errors import InputError
from fapa.run import RunConfig, Session, run
from fapa.sim.push import make_push
from fapa.sweep import prefix

WALL = ("wall_time_s", "real_time_factor", "tick_ms")


def _same_run(summary: dict) -> dict:
    """A summary without what depends on the machine's speed."""
    out = {k: v for k, v in summary.items() if k not in WALL}
    for key in ("mpc", "fapa", "planner"):
        if isinstance(out.get(key), dict):
            out[key] = {k: v for k, v in out[key].items() if "ms" not in k}
    return out


@pytest.fixture
def sharing(monkeypatch):
    monkeypatch.setattr(prefix, "ENABLED", True)
    yield
    while prefix._PREFIXES:
        prefix._PREFIXES.popitem()[1].close()


@pytest.mark.skipif(
    not prefix.shareable(RunConfig(pushes=(make_push(1, 1, (1, 0, 0)),))), reason="Linux only"
)
def test_a_run_continued_from_a_shared_prefix_is_the_run_from_the_start(sharing):
    base = RunConfig(scene="world:stairs-up:3", plant="template", adapt="f-fapa", duration=7.5)
    outcomes = set()
    for direction in ((-2, -1, 0), (1, 0, 0)):
        for magnitude in (20.0, 10.0):
            config = replace(base, pushes=(make_push(4.5, magnitude, direction),))
            fresh, shared = run(config).summary, prefix.run_summary(config)
            assert _same_run(shared) == _same_run(fresh)
            outcomes.add(fresh["outcome"])
    assert outcomes == {"completed", "infeasible"}  # both kinds of end were compared
    assert len(prefix._PREFIXES) == 1  # one prefix served the four runs
    pid = next(iter(prefix._PREFIXES.values())).pid
    assert pid != os.getpid()


@pytest.mark.skipif(
    not prefix.shareable(RunConfig(pushes=(make_push(1, 1, (1, 0, 0)),))), reason="Linux only"
)
def test_a_full_body_run_continues_from_its_prefix_with_the_same_physics(sharing):
    config = RunConfig(
        scene="empty",
        plant="talos",
        adapt="f-fapa",
        duration=2.5,
        pushes=(make_push(1.5, 15.0, (-2, -1, 0)),),
    )
    assert _same_run(prefix.run_summary(config)) == _same_run(run(config).summary)


def test_runs_that_write_files_or_are_not_pushed_start_from_zero(tmp_path: Path):
    pushed = (make_push(1.0, 5.0, (1, 0, 0)),)
    assert prefix.shareable(RunConfig(pushes=pushed)) == os.uname().sysname.startswith("Linux")
    assert not prefix.shareable(RunConfig())
    assert not prefix.shareable(RunConfig(pushes=pushed, rrd=tmp_path / "r.rrd"))
    assert not prefix.shareable(RunConfig(pushes=pushed, summary=tmp_path / "s.json"))
    assert prefix.prefix_ticks(RunConfig(pushes=pushed)) == 100


def test_a_session_advanced_in_parts_is_the_run_in_one_go():
    config = RunConfig(
        scene="two-patches",
        plant="template",
        adapt="v-fapa",
        pushes=(make_push(4.5, 12, (-2, -1, 0)),),
    )
    session = Session.start(config)
    session.advance(200)
    assert session.k == 200 and not session.ended
    session.advance(350)
    session.advance()
    assert session.ended
    assert _same_run(session.finish().summary) == _same_run(run(config).summary)


def test_pushes_that_have_started_cannot_be_set():
    session = Session.start(RunConfig(scene="empty", plant="template", duration=3.0))
    session.advance(100)
    with pytest.raises(InputError, match="next tick"):
        session.set_pushes((make_push(0.5, 5.0, (1, 0, 0)),))
    with pytest.raises(InputError, match="end of the run"):
        session.set_pushes((make_push(2.995, 5.0, (1, 0, 0), 0.02),))
    session.set_pushes((make_push(1.0, 5.0, (1, 0, 0)),))  # from the next tick on: accepted
    session.advance()
    assert session.finish().summary["pushes"][0]["applied"]
