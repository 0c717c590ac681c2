"""The plant behind the emulated bench: the unit's two sides with a contact that can only push."""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.signal

from ..physics.disturbances import wall_map
from ..physics.drive import pid_for_loaded_servo, side_plants
from ..physics.plant import PAD_RADIUS


class UnilateralPlant:
    """Both sides of the unit behind the bench: per side the pad is the reflected mass m on its
    drive's PID servo (the linear station's identified Pn, ``station.linear``), pressed by a contact
    that can only push: F = max(0, F0 + ke (dh + w) + be (hdot + wdot)). Stepped with ``substeps``
    zero-order-hold steps of the contact-free servo per period, the contact force held over each."""

    def __init__(self, config, geom, h0, period: float, substeps: int = 2):

        m = config.linear.servo_mass
        self.F0, self.h0 = config.initial_force, np.asarray(h0)
        self.W = wall_map(geom)
        self.dt, self.n = period / substeps, substeps
        blocks_a, blocks_b, k, b = [], [], [], []
        for a1, a0, k_i, b_i in side_plants(config):
            kp, ki, kd = pid_for_loaded_servo(m, k_i, b_i, a1, a0)
            Ac = np.array([[0, 1, 0], [-kp / m, -kd / m, ki / m], [-1, 0, 0]], float)
            Bc = np.array([[0, 0], [kp / m, -1 / m], [1, 0]], float)   # inputs: dh_cmd, contact force above F0
            Ad, Bd, *_ = scipy.signal.cont2discrete((Ac, Bc, np.eye(3), np.zeros((3, 2))), self.dt, "zoh")
            blocks_a.append(Ad), blocks_b.append(Bd), k.append(k_i), b.append(b_i)
        # state [dh1, hdot1, z1, dh2, hdot2, z2]; inputs [dh_cmd1, dh_cmd2, f1, f2]
        self.A = scipy.linalg.block_diag(*blocks_a)
        self.B = np.zeros((6, 4))
        for i, Bd in enumerate(blocks_b):
            self.B[3 * i:3 * i + 3, i], self.B[3 * i:3 * i + 3, 2 + i] = Bd[:, 0], Bd[:, 1]
        self.k, self.b = np.array(k), np.array(b)
        self.face0 = self.h0 + PAD_RADIUS - config.initial_force / self.k
        self.x = np.zeros(6)
        self.w_prev = None

    def faces(self, w):
        return self.face0 - w

    def contact(self, w, wdot):
        return np.maximum(0.0, self.F0 + self.k * (self.x[[0, 3]] + w) + self.b * (self.x[[1, 4]] + wdot))

    def step(self, dh_cmd, wall, brush):
        """One period; returns the pad distances h, their rates, the contact forces and w."""
        w = self.W @ wall + brush
        wdot = np.zeros(2) if self.w_prev is None else (w - self.w_prev) / (self.dt * self.n)
        self.w_prev = w
        u = np.empty(4)
        u[:2] = dh_cmd
        for _ in range(self.n):
            u[2:] = self.contact(w, wdot) - self.F0
            self.x = self.A @ self.x + self.B @ u
        return self.h0 + self.x[[0, 3]], self.x[[1, 4]], self.contact(w, wdot), w
