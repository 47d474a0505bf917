"""Shared fixtures: the robots and the shipped scenes, built once."""

from __future__ import annotations

import pytest

from fapa.robot import RobotParams, load_robot
from fapa.scene import Scene, load_scene


@pytest.fixture(scope="session")
def template() -> RobotParams:
    return load_robot("template")


@pytest.fixture(scope="session")
def talos() -> RobotParams:
    return load_robot("talos")


@pytest.fixture(scope="session")
def g1() -> RobotParams:
    return load_robot("g1")


@pytest.fixture(scope="session")
def scenes(template: RobotParams) -> dict[str, Scene]:
    return {n: load_scene(n).build(template) for n in ("empty", "two-patches", "stairs")}
