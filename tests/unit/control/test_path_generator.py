"""The force-feedback path generator (paper B Eq. 24-29) stepped on its own with prescribed poses."""

import numpy as np
from jointsim.components.control.path_generator import PathGenerator

F_CD, K_Z = 10.0, 1300.0


class Stepper:
    """Steps the block's update at its own period with the measured pose ``x`` (zero velocities)."""

    def __init__(self, **params):
        self.pg = PathGenerator("pg", **params)
        self.model = self.pg.model
        self.p = self.pg.parameter_vector
        self.x = self.pg.state_start()
        self.x_d = np.zeros(4)

    def inputs(self, x):
        zeros = np.zeros(4)
        return np.concatenate([self.x_d, zeros, zeros, x, zeros])

    def run(self, x, seconds):
        for _ in range(int(round(seconds / self.pg.sample_period))):
            self.x = np.asarray(self.model.dyn(0.0, self.x, self.inputs(x), self.p)).ravel()
        return self.outputs(x)

    def outputs(self, x):
        y = np.asarray(self.model.out(0.0, self.x, self.inputs(x), self.p)).ravel()
        sl = self.model.y_layout.slices
        return {name: y[s] for name, s in sl.items()}


def test_without_contact_the_path_is_the_reference():
    s = Stepper()
    y = s.run(np.zeros(4), 0.1)
    assert np.all(y["collision"] == 0) and np.allclose(y["x_pg"], s.x_d)


def test_a_rigid_contact_is_held_at_f_cd_and_the_hold_does_not_chase_the_pose():
    s = Stepper()
    touching = np.array([0.0, 0.0, 0.02, 0.0])  # the table holds the tool 20 mm above x_d: 26 N
    y = s.run(touching, 1.0)
    assert y["collision"][2] == 1 and np.all(y["collision"][[0, 1, 3]] == 0)
    f_hat = K_Z * (touching[2] - y["x_pg"][2])  # Eq. 24 at rest
    assert abs(f_hat - F_CD) < 1e-6
    held = y["x_pg"][2]
    # the tool sinks 0.5 mm (a softer spot, still pressing above 0.9 F_cd): the held pose stays latched
    y = s.run(touching - np.array([0, 0, 0.5e-3, 0]), 0.5)
    assert y["collision"][2] == 1 and abs(y["x_pg"][2] - held) < 1e-9


def test_the_hold_is_released_when_the_contact_gives_way():
    s = Stepper()
    y = s.run(np.array([0.0, 0.0, 0.02, 0.0]), 1.0)
    assert y["collision"][2] == 1
    # the obstacle is gone and the tool has moved to the held pose: it presses with nothing
    y = s.run(y["x_pg"].copy(), 0.05)
    assert y["collision"][2] == 0
    y = s.run(np.zeros(4), 1.0)
    assert np.allclose(y["x_pg"], s.x_d, atol=1e-6)  # back on the reference


def test_re_solving_eq26_each_cycle_chases_a_yielding_pose():
    # latch = 0 re-solves the holding pose from the measured one each cycle, so when the pose keeps
    # moving the held path moves with it (why the latched hold is the default)
    s = Stepper(latch=0.0)
    x = np.array([0.0, 0.0, 0.02, 0.0])
    s.run(x, 1.0)
    y = s.run(x + np.array([0, 0, 0.01, 0]), 1.0)
    assert y["collision"][2] == 1 and abs(K_Z * (x[2] + 0.01 - y["x_pg"][2]) - F_CD) < 1e-3


def test_the_generated_acceleration_is_the_rate_of_the_generated_speed_through_a_hold_and_release():
    """VDC's feedforward M ddq_r is only the rate of M dq_r when ddx_pg is the rate of dx_pg (paper B
    Eq. 20-23 need it). At release the holding target jumps to the pose, so x_h accelerates at
    w_hold^2 x F_cd/K (about 7 m/s2) while the blend c is still near 1: omitting c ddx_h left that out
    of ddx_pg and put 1.7 W into V at the table's release in the collision run."""
    pg = PathGenerator("pg", size=1, window=1e-3)
    model, p, x, h = pg.model, pg.parameter_vector, pg.state_start(), pg.sample_period
    sl = model.y_layout.slices
    w = np.pi / 1.5  # the reference presses 15 mm into a wall at 5 mm and comes back out
    rows = []
    for k in range(int(1.5 / h)):
        t = k * h
        xd, dxd, ddxd = 0.02 * np.sin(w * t) ** 2, 0.02 * w * np.sin(2 * w * t), 0.04 * w * w * np.cos(2 * w * t)
        xm, dxm = (xd, dxd) if xd < 0.005 else (0.005, 0.0)
        u = np.array([xd, dxd, ddxd, xm, dxm])
        y = np.asarray(model.out(t, x, u, p)).ravel()
        rows.append((y[sl["dx_pg"]][0], y[sl["ddx_pg"]][0], y[sl["collision"]][0]))
        x = np.asarray(model.dyn(t, x, u, p)).ravel()
    dx_pg, ddx_pg, flag = np.array(rows).T
    assert flag.max() == 1 and flag[-1] == 0  # held, then released
    rate = np.diff(dx_pg) / h
    assert np.max(np.abs(ddx_pg)) > 5.0  # the release's acceleration is there
    assert np.max(np.abs(rate - ddx_pg[1:])) < 0.01  # and it is the speed's rate, step by step
