"""The one exception tree of fapa.

Every error the library raises on purpose derives from :class:`FapaError`.
Messages name the bad value and, where there is a finite set of valid
alternatives, list them.
"""

from __future__ import annotations


class FapaError(Exception):
    """Base class of every error fapa raises on purpose."""


class InputError(FapaError):
    """Bad user input: a malformed scene, push spec, option or file."""


class SceneError(InputError):
    """A scene file or scene name that cannot be used."""


class RobotError(InputError):
    """A robot that does not exist or whose description is malformed."""


class PlanError(InputError):
    """A footstep plan that violates the world or the gait bounds."""


class SolverError(FapaError):
    """A numerical solver failed in a way the caller must know about."""


class NoPlanError(PlanError):
    """The footstep planner found no plan to the goal (the message names why)."""
