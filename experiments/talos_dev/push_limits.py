"""Largest tolerated push (no adaptation): template vs Talos, by bisection on the magnitude.

Usage: push_limits.py [--scene empty] [--times 3.7,4.2] [--durations 0.01,0.1]
                      [--plants template,talos,talos-dob] [--out FILE.json]

A push A [m/s²] × duration along a horizontal direction at a time; "tolerated"
means the run goes on without an infeasible IS-MPC tick or a fall for
``--after`` seconds past the push. ``talos`` is the run loop as it is (its
estimator gets the measured CoM state only); ``talos-dob`` also hands the
estimator the CoM velocity change that the plant measures external forces
cause (``FullBodyRunPlant.external_velocity_change``), the change to
``fapa/run.py`` proposed in the report.
"""

from __future__ import annotations

import argparse
import json
import logging
import tempfile
from pathlib import Path

import fapa.run as frun
from fapa.estimator import ComEstimator
from fapa.sim.fullbody import FullBodyRunPlant
from fapa.sim.push import make_push

DIRECTIONS = {
    "+x": (1.0, 0.0, 0.0),
    "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
}


def install_dob() -> None:
    """Feed the measured external velocity change to the estimator (what the proposed diff does)."""
    holder: dict[str, FullBodyRunPlant] = {}
    orig_init = FullBodyRunPlant.__init__
    orig_update = ComEstimator.update

    def init(self, *a, **k):
        orig_init(self, *a, **k)
        holder["plant"] = self

    def update(self, predicted, com, velocity, external_velocity_change=None):
        plant = holder.get("plant")
        if external_velocity_change is None and plant is not None and plant.plant._tick_dt > 0:
            external_velocity_change = plant.external_velocity_change()
        return orig_update(self, predicted, com, velocity, external_velocity_change)

    FullBodyRunPlant.__init__ = init  # type: ignore[method-assign]
    ComEstimator.update = update  # type: ignore[method-assign]


def tolerated(
    plant: str, scene: str, t: float, a: float, d: tuple, dur: float, after: float
) -> tuple[bool, str]:
    push = make_push(t, a, d, dur)
    name = "talos" if plant.startswith("talos") else "template"
    cfg = frun.RunConfig(
        scene=scene, plant=name, robot="talos", pushes=(push,), duration=t + dur + after
    )
    s = frun.run(cfg).summary
    return s["outcome"] == "completed", s["outcome"]


def limit(plant, scene, t, d, dur, after, hi, tol) -> float:
    lo = 0.0
    ok, _ = tolerated(plant, scene, t, hi, d, dur, after)
    if ok:
        return hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        ok, _ = tolerated(plant, scene, t, mid, d, dur, after)
        lo, hi = (mid, hi) if ok else (lo, mid)
    return lo


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default="empty")
    ap.add_argument("--times", default="3.7,4.2")
    ap.add_argument("--durations", default="0.01,0.1")
    ap.add_argument("--plants", default="template,talos,talos-dob")
    ap.add_argument("--directions", default="+x,-x,+y,-y")
    ap.add_argument("--after", type=float, default=3.0)
    ap.add_argument("--out", default=str(Path(tempfile.gettempdir()) / "push_limits.json"))
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    results = []
    for plant in args.plants.split(","):
        if plant == "talos-dob":
            install_dob()
        for dur in (float(x) for x in args.durations.split(",")):
            hi, tol = (20.0, 0.1) if dur <= 0.02 else (4.0, 0.02)
            for t in (float(x) for x in args.times.split(",")):
                for dname in args.directions.split(","):
                    a = limit(plant, args.scene, t, DIRECTIONS[dname], dur, args.after, hi, tol)
                    row = {
                        "plant": plant,
                        "t": t,
                        "duration": dur,
                        "direction": dname,
                        "A_max": round(a, 3),
                        "force_N": round(a * 90.272, 1),
                        "dv_mps": round(a * dur, 4),
                    }
                    results.append(row)
                    print(json.dumps(row), flush=True)
    Path(args.out).write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
