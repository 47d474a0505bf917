"""Tests of fapa.viz: body meshes are checked plain data; importing it does not import rerun."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from fapa.errors import InputError
from fapa.viz import BodyMesh


def test_a_body_mesh_with_bad_face_indices_is_refused() -> None:
    with pytest.raises(InputError, match="face indices"):
        BodyMesh("b", np.zeros((3, 3)), np.array([[0, 1, 3]]))


def test_importing_fapa_viz_does_not_import_rerun() -> None:
    code = (
        "import sys, fapa.viz, fapa.telemetry, fapa.plan\n"
        "fapa.viz.BodyMesh('b', [[0, 0, 0]] * 3, [[0, 1, 2]])\n"
        "assert 'rerun' not in sys.modules, 'rerun imported'\n"
        "fapa.viz.RunRecorder\n"
        "assert 'rerun' in sys.modules\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
