"""A hand-made walking reference: LIP CoM from a piecewise-linear ZMP, smooth swing arcs."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fapa.kinematics import SoleReference, WholeBodyReference


@dataclass(frozen=True)
class Step:
    side: str  # the foot that moves
    target: np.ndarray  # (3,) landing sole centre
    yaw: float = 0.0


class ScriptedWalk:
    """Footsteps → ZMP (moves during double support) → LIP CoM; swing arcs in single support."""

    def __init__(
        self,
        left0,
        right0,
        steps,
        com0,
        com_height,
        t_ds=0.4,
        t_ss=0.7,
        t_start=0.6,
        t_end=1.0,
        swing_height=0.05,
        dt=0.001,
    ):
        g = 9.81
        self.eta = math.sqrt(g / com_height)
        self.steps = steps
        self.t_ds, self.t_ss, self.t_start = t_ds, t_ss, t_start
        self.swing_height = swing_height
        # phases: [start hold][ds, ss]*n [final ds to mid][end hold]
        self.n = len(steps)
        self.T = t_start + self.n * (t_ds + t_ss) + t_ds + t_end
        feet = {"left": (np.asarray(left0, float), 0.0), "right": (np.asarray(right0, float), 0.0)}
        self.foot_hist = []  # per step: (stance side, stance pos, swing start, swing end, yaw0, yaw1)
        for st in steps:
            stance = "right" if st.side == "left" else "left"
            p0, y0 = feet[st.side]
            self.foot_hist.append(
                (
                    stance,
                    feet[stance][0].copy(),
                    p0.copy(),
                    np.asarray(st.target, float),
                    y0,
                    st.yaw,
                )
            )
            feet[st.side] = (np.asarray(st.target, float), st.yaw)
        self.final = feet
        # ZMP samples
        self.dt = dt
        ts = np.arange(0.0, self.T + dt, dt)
        self.ts = ts
        zmp3 = np.array([self._zmp(t, left0, right0, dims=3) for t in ts])
        zmp = zmp3[:, :2]
        # CoM height: com_height above the ZMP height, smoothed like the LIP
        self.com_zs = com_height + zmp3[:, 2]
        lam = math.exp(-self.eta * dt)
        xu = np.empty_like(zmp)
        xu[-1] = zmp[-1]
        for k in range(len(ts) - 2, -1, -1):
            xu[k] = lam * xu[k + 1] + (1 - lam) * zmp[k]
        xc = np.empty_like(zmp)
        xc[0] = np.asarray(com0, float)[:2]
        for k in range(len(ts) - 1):
            # exact for constant xu over the step
            xc[k + 1] = xu[k] + (xc[k] - xu[k]) * lam
        self.zmp, self.xu, self.xc = zmp, xu, xc
        self.vc = self.eta * (xu - xc)
        self.com_z = float(com0[2])

    def _zmp(self, t, left0, right0, dims=2):
        mid0 = 0.5 * (np.asarray(left0, float) + np.asarray(right0, float))[:dims]
        if t < self.t_start:
            return mid0
        tt = t - self.t_start
        prev = mid0
        for i, (stance, ps, *_rest) in enumerate(self.foot_hist):
            if tt < self.t_ds:
                s = tt / self.t_ds
                return (1 - s) * prev + s * ps[:dims]
            tt -= self.t_ds
            if tt < self.t_ss:
                return ps[:dims]
            tt -= self.t_ss
            prev = ps[:dims]
        fl, fr = self.final["left"][0], self.final["right"][0]
        mid = 0.5 * (fl + fr)[:dims]
        if tt < self.t_ds:
            s = tt / self.t_ds
            return (1 - s) * prev + s * mid
        return mid

    def reference(self, t: float) -> WholeBodyReference:
        k = min(int(round(t / self.dt)), len(self.ts) - 1)
        com = np.array([*self.xc[k], self.com_zs[k] + (self.com_z - self.com_zs[0])])
        k1 = min(k + 1, len(self.ts) - 1)
        vz = (self.com_zs[k1] - self.com_zs[k]) / self.dt
        vcom = np.array([*self.vc[k], vz])
        feet = {}
        support = "double"
        tt = t - self.t_start
        # foot poses: replay the step list up to t
        left_p, right_p = None, None
        cur = {"left": None, "right": None}
        # initial
        cur["left"] = SoleReference(
            self.foot_hist[0][1] if self.foot_hist[0][0] == "left" else self.foot_hist[0][2], 0.0
        )
        cur["right"] = SoleReference(
            self.foot_hist[0][1] if self.foot_hist[0][0] == "right" else self.foot_hist[0][2], 0.0
        )
        if tt >= 0:
            for stance, ps, p0, p1, y0, y1 in self.foot_hist:
                swing = "left" if stance == "right" else "right"
                if tt < self.t_ds:
                    break
                tt -= self.t_ds
                if tt < self.t_ss:
                    s = tt / self.t_ss

                    def quintic(u, du):
                        u = min(max(u, 0.0), 1.0)
                        inside = 0.0 < u < 1.0
                        return (
                            10 * u**3 - 15 * u**4 + 6 * u**5,
                            (30 * u**2 - 60 * u**3 + 30 * u**4) * du if inside else 0.0,
                        )

                    # horizontal motion in the middle 80 %, height change in the first
                    # (up) or last (down) 60 %, plus a clearance bump
                    sh, dsh = quintic((s - 0.1) / 0.8, 1.0 / (0.8 * self.t_ss))
                    up = p1[2] >= p0[2]
                    sv, dsv = quintic(s / 0.6 if up else (s - 0.4) / 0.6, 1.0 / (0.6 * self.t_ss))
                    pos = p0 + sh * (p1 - p0)
                    vel = dsh * (p1 - p0)
                    zb = 0.5 * (1 - math.cos(2 * math.pi * s))
                    dzb = math.pi * math.sin(2 * math.pi * s) / self.t_ss
                    pos[2] = p0[2] + sv * (p1[2] - p0[2]) + zb * self.swing_height
                    vel[2] = dsv * (p1[2] - p0[2]) + dzb * self.swing_height
                    cur[swing] = SoleReference(pos, y0 + sh * (y1 - y0), vel, dsh * (y1 - y0))
                    support = stance
                    break
                tt -= self.t_ss
                cur[swing] = SoleReference(p1, y1)
        return WholeBodyReference(
            com=com, com_velocity=vcom, left=cur["left"], right=cur["right"], support=support
        )
