"""Tests of fapa.sweep.plots: polar plots per push time and the phase heatmap."""

from sweeps import fake_threshold, spec_file

from fapa.cli import main
from fapa.sweep import load_spec, run_sweep


def test_plots_are_polar_per_push_time_and_a_phase_heatmap(tmp_path, capsys):
    spec = spec_file(
        tmp_path,
        """
scenes = ["empty", "two-patches"]
adapt = ["none"]
directions = 4
phases = [0.0, 0.5]
phase_step = 4
magnitudes = [5.0, 10.0]
""",
    )
    out = tmp_path / "out"
    run_sweep(load_spec(spec), out, workers=2, runner=fake_threshold)
    assert main(["plot", str(out)]) == 0
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert "heatmap-phase.png" in pngs and len([p for p in pngs if p.startswith("polar-")]) == 2
    assert all((out / p).stat().st_size > 10_000 for p in pngs)
    capsys.readouterr()
    assert main(["plot", str(tmp_path / "empty")]) == 2
    assert "no sweep results" in capsys.readouterr().err
