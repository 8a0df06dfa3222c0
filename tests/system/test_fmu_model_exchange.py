"""Model-exchange FMUs integrated by jointsim (issue 17): a bouncing ball written in C
(fmus/c/reference_ball.h, FMI 2.0 and 3.0 wrappers) with a state event (the bounce), a time event
(a kick) and a step event, against its exact piecewise-parabolic solution."""

import numpy as np
import pytest
from jointsim.fmus import FMUBlock
from jointsim.fmus.reference_fmus import build_reference_me_fmu
from jointsim.systems import Diagram

G, E, H0, T_KICK, KICK = 9.81, 0.7, 1.0, 0.55, 2.0


def exact(times):
    """h(t) of the ball and its number of bounces up to times[-1], event by event: bounces v := -E v
    at h = 0, the kick v += KICK at T_KICK."""
    t, h, v, kicked, bounces = 0.0, H0, 0.0, False, 0
    events = [(t, h, v)]
    while True:
        t_ground = t + (v + np.sqrt(v * v + 2 * G * h)) / G  # h reaches 0, falling
        kick_now = not kicked and T_KICK < t_ground
        t_next = T_KICK if kick_now else t_ground
        if t_next > times[-1]:
            break
        dt = t_next - t
        h, v, t = h + v * dt - G / 2 * dt * dt, v - G * dt, t_next
        if kick_now:
            v, kicked = v + KICK, True
        else:
            h, v, bounces = 0.0, -E * v, bounces + 1
        events.append((t, h, v))
    out = []
    for time in times:
        t0, h0, v0 = [e for e in events if e[0] <= time][-1]
        out.append(h0 + v0 * (time - t0) - G / 2 * (time - t0) ** 2)
    return np.array(out), bounces


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def ball(tmp_path_factory, request):
    return build_reference_me_fmu(tmp_path_factory.mktemp("me"), fmi_version=request.param)


def test_a_model_exchange_fmu_with_state_time_and_step_events_matches_the_exact_bounces(ball):
    block = FMUBlock("ball", ball)
    assert block.interface == "model exchange"
    d = Diagram("ball")
    d.add(block)
    r = d.simulate(t_end=3.0, step=1e-3)
    h_exact, bounces = exact(r.time)
    assert np.max(np.abs(r["ball.h"].ravel() - h_exact)) < 1e-6
    assert r["ball.bounces"].ravel()[-1] == bounces == 5  # every bounce located, none doubled
    assert r["ball.step_events"].ravel()[-1] == 1  # the step event ran its event iteration once


def test_the_events_do_not_depend_on_the_communication_step(ball):
    runs = []
    for h in (1e-3, 4e-3):
        d = Diagram("ball")
        d.add(FMUBlock("ball", ball))
        runs.append(d.simulate(t_end=2.0, step=h, output_step=4e-3))
    assert np.max(np.abs(runs[0]["ball.h"] - runs[1]["ball.h"])) < 1e-6


def test_interfaces_jointsim_cannot_run_are_refused_saying_what_is_missing(tmp_path):
    import zipfile

    from jointsim.fmus import FMUError
    from jointsim.fmus.reference_fmus import build_reference_fmu

    src = build_reference_fmu("rotor", tmp_path, fmi_version=3)
    clocked = tmp_path / "clocked.fmu"
    clock = ('<Clock name="tick" valueReference="99" causality="input" variability="discrete" '
             'intervalVariability="triggered"/>')
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(clocked, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                data = data.decode().replace("</ModelVariables>", f"  {clock}\n  </ModelVariables>").encode()
            zout.writestr(item, data)
    with pytest.raises(FMUError, match="clocked FMUs are not supported .*activate clocks: tick"):
        FMUBlock("c", clocked)
