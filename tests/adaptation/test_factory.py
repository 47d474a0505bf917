"""The strategy of each mode and solver name; unknown names refused with the valid ones."""

from __future__ import annotations

import typing

import pytest

from fapa.adaptation import (
    MODES,
    SOLVERS,
    FapaParams,
    FFapa,
    FFapaSolver,
    Mode,
    VFapaBonmin,
    VFapaBranch,
    VFapaSearch,
    VFapaSolver,
    make_fapa,
)
from fapa.errors import InputError


def test_unknown_modes_and_solvers_are_refused_with_the_valid_names(template, scenes, params):
    world, _ = scenes["empty"]
    with pytest.raises(InputError, match="f-fapa, v-fapa"):
        make_fapa(template, world, params, mode="x-fapa")
    with pytest.raises(InputError, match="bonmin"):
        make_fapa(template, world, params, mode="v-fapa", solver="knitro")
    assert set(SOLVERS) == {"f-fapa", "v-fapa"}
    assert "default" in SOLVERS["f-fapa"] and "ipopt" in SOLVERS["f-fapa"]
    assert "bonmin" in SOLVERS["v-fapa"]


def test_the_valid_names_are_those_of_the_literal_types():
    assert MODES == typing.get_args(Mode)
    assert SOLVERS["f-fapa"] == typing.get_args(FFapaSolver)
    assert SOLVERS["v-fapa"] == typing.get_args(VFapaSolver)


def test_a_solver_of_the_other_mode_is_refused_naming_this_modes_solvers(template, scenes, params):
    world, _ = scenes["empty"]
    with pytest.raises(
        InputError, match=r"unknown f-fapa solver 'bonmin'; available: default, sqp, ipopt"
    ):
        make_fapa(template, world, params, mode="f-fapa", solver="bonmin")
    with pytest.raises(InputError, match="horizon must be >= 1"):
        make_fapa(template, world, params, params=FapaParams(horizon=0))


STRATEGIES = [
    ("f-fapa", "default", FFapa, ("sqp", "ipopt")),
    ("f-fapa", "sqp", FFapa, ("sqp",)),
    ("f-fapa", "ipopt", FFapa, ("ipopt",)),
    ("v-fapa", "default", VFapaBranch, ("sqp", "ipopt")),
    ("v-fapa", "ipopt", VFapaBranch, ("ipopt",)),
    ("v-fapa", "exhaustive", VFapaSearch, ("sqp", "ipopt")),
    ("v-fapa", "bonmin", VFapaBonmin, ("ipopt",)),
]


@pytest.mark.parametrize(("mode", "solver", "cls", "attempts"), STRATEGIES)
def test_every_mode_and_solver_name_makes_its_strategy(
    template, scenes, params, mode, solver, cls, attempts
):
    world, _ = scenes["two-patches"]
    fapa = make_fapa(template, world, params, mode, solver)
    assert type(fapa) is cls
    assert (fapa.mode, fapa.solver, fapa.attempts) == (mode, solver, attempts)


def test_every_valid_name_pair_is_in_the_table_above():
    pairs = {(m, s) for m, names in SOLVERS.items() for s in names}
    assert pairs == {(m, s) for m, s, _, _ in STRATEGIES}
