"""The independent check of an adapted subplan: bounds (12)–(14), phase, and exact eq. (9).

The guarantee does not rest on the NLP's smooth form of (21): every solution
is checked before it is reported, with the exact sampled eq. (9)
(:func:`fapa.mpc.feasibility_from`; Prop. 1: the IS-MPC QP is then feasible)
of the IS-MPC problem of the overridden plan, built as
:func:`fapa.mpc.build_problem` builds it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fapa.adaptation.geometry import CHECK_TOL, Geometry
from fapa.adaptation.problem import DS, SS, TH, FapaProblem, X, Y, Z
from fapa.mpc import LipState, MpcParams, StabilityRow, feasibility_from, frame_state, stability_row
from fapa.plan import Footstep, Plan


class Checker:
    """Verifies adapted subplans for one robot, world and IS-MPC parametrization."""

    def __init__(self, geometry: Geometry, mpc_params: MpcParams) -> None:
        self.geometry = geometry
        self.bounds = geometry.robot.bounds
        self.mpc_params = mpc_params
        self._row: StabilityRow = stability_row(mpc_params)
        self._offsets = mpc_params.dt * np.arange(1, mpc_params.P + 1)

    def check(
        self, problem: FapaProblem, subplan: Sequence[Footstep]
    ) -> tuple[str, np.ndarray | None]:
        """Verify an adapted subplan independently of the NLP.

        Checks the timing bounds (13) (fixed entries unchanged), the kinematic
        region (12) with the height and yaw bounds, the patches (14) of
        ``problem``, that the phase at t_k is unchanged, and eq. (9) of the
        IS-MPC problem of the overridden plan at t_k.

        Returns:
            ('' or why it fails, the per-axis margins of (9) [m], or None when
            a check before (9) fails).
        """
        why = self.violated(problem, subplan)
        if why:
            return why, None
        new = problem.plan.override(problem.l, subplan)
        phase = new.phase_at(problem.t)
        if phase.step != problem.l or phase.in_double_support != problem.in_double_support:
            return "the current phase would end in the past", None
        margins = self.mpc_margins(problem.state, new, problem.t)
        if float(np.min(margins)) < 0.0:
            return (
                f"IS-MPC infeasible on the adapted plan (margin {np.min(margins):.2e} m)",
                margins,
            )
        return "", margins

    def violated(self, problem: FapaProblem, subplan: Sequence[Footstep]) -> str:
        """Why the subplan violates (12)–(14) or a fixed entry ('' if it does not)."""
        # Plain floats: a handful of values, where numpy costs more than it saves.
        b, n, tol, l = self.bounds, problem.n, CHECK_TOL, problem.l
        rows = [(f.x, f.y, f.z, f.theta, f.t_ds, f.t_ss) for f in subplan]
        if not all(math.isfinite(v) for r in rows for v in r):
            return "non-finite values"
        lbx, ubx = problem.lbx, problem.ubx
        for k in problem.fixed_entries:
            if abs(rows[k % n][k // n] - lbx[k]) > 1e-12:
                return "a fixed component changed"
        last = len(problem.plan.steps) - 1
        for i, r in enumerate(rows):
            ds_free = lbx[DS * n + i] != ubx[DS * n + i]
            ss_free = lbx[SS * n + i] != ubx[SS * n + i] and l + i != last
            if (ds_free and not b.t_ds.contains(r[DS], tol)) or (
                ss_free and not b.t_ss.contains(r[SS], tol)
            ):
                return f"footstep {l + i}: timing ({r[DS]:.4f}, {r[SS]:.4f}) s outside (13)"
        geo = self.geometry
        for i in range(1, n):
            prev, r = rows[i - 1], rows[i]
            c, s_ = math.cos(prev[TH]), math.sin(prev[TH])
            dx, dy = r[X] - prev[X], r[Y] - prev[Y]
            lx, ly = c * dx + s_ * dy, -s_ * dx + c * dy
            for (nx, ny), off in zip(*geo.kin_rows[subplan[i].side], strict=True):
                if nx * lx + ny * ly - off < -tol:
                    return f"footstep {l + i}: outside the kinematic region (12)"
            if not b.dz.contains(r[Z] - prev[Z], tol):
                return f"footstep {l + i}: height change outside (12)"
            if not b.dtheta.contains(r[TH] - prev[TH], tol):
                return f"footstep {l + i}: yaw change outside (12)"
            if problem.fixed[i - 1]:
                continue
            k = problem.patches[i - 1]
            z_patch, edges = geo.patch_rows[k]
            if abs(r[Z] - z_patch) > tol or any(
                ax * r[X] + ay * r[Y] > bb + tol for ax, ay, bb in edges
            ):
                return f"footstep {l + i}: off patch {k} (14)"
        return ""

    def mpc_margins(self, state: LipState, plan: Plan, t: float) -> np.ndarray:
        """Margins (3,) [m] of eq. (9) of the IS-MPC problem at t (as :func:`build_problem`)."""
        mp = self.mpc_params
        support = plan.support_footstep(t)
        origin, yaw = support.position, support.theta
        x0 = frame_state(state, origin, yaw, mp.rest_height)
        world_c = plan.box_centres(t + self._offsets)
        c, s = math.cos(yaw), math.sin(yaw)
        centres = np.empty_like(world_c)
        dx, dy = world_c[:, 0] - origin[0], world_c[:, 1] - origin[1]
        centres[:, 0] = c * dx + s * dy
        centres[:, 1] = -s * dx + c * dy
        centres[:, 2] = world_c[:, 2] - origin[2]
        return np.asarray(feasibility_from(x0, centres, mp, self._row).margins)
