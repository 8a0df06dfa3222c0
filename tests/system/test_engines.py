"""Both engines on the same symbolic diagrams, against each other and against references that
someone else computed: an exact solution and python-control's discrete-time simulation."""

import control
import numpy as np
import pytest
from jointsim.components import rotational
from jointsim.components.basic import DiscretePI, MassSpringDamper, PDController, Rotor
from jointsim.components.ports import Angle, Torque
from jointsim.components.sources import Chirp, Step
from jointsim.systems import Diagram, DivergenceError


def multirate() -> Diagram:
    """A rotor under a 1 kHz PD with a 250 Hz outer PI (offset by one base step) on the angle."""
    d = Diagram("multirate")
    d.add(Rotor("plant", J=0.01, c=0.02, k=1.0))
    d.add(PDController("pd", sample_period=1e-3, kp=3.0, kd=0.1))
    d.add(DiscretePI("outer", sample_period=4e-3, sample_offset=1e-3, in_quantity=Angle,
                     out_quantity=Angle, kp=0.5, ki=2.0))
    d.add(Chirp("ref", amplitude=0.5, f0=0.2, f1=2.0, duration=2.0, quantity=Angle))
    d.connect("ref.y", "outer.ref")
    d.connect("plant.phi", "outer.meas")
    d.connect("outer.y", "pd.ref")
    d.connect("plant.phi", "pd.phi")
    d.connect("plant.w", "pd.w")
    d.connect("pd.tau", "plant.tau")
    return d


def test_compiled_and_stepwise_agree_on_a_multirate_diagram():
    d = multirate()
    a = d.simulate(2.0, step=2.5e-4, engine="compiled")
    b = d.simulate(2.0, step=2.5e-4, engine="stepwise")
    assert a.info["engine"] == "compiled" and b.info["engine"] == "stepwise"
    for name in ("plant.phi", "plant.w", "pd.tau", "outer.y", "outer.integral"):
        assert np.max(np.abs(a[name] - b[name])) <= 1e-10, name
    assert np.ptp(a["outer.y"]) > 0.1  # the loop actually moved


def test_zero_order_hold_between_samples():
    """Recorded at every base step (0.25 ms): the 1 kHz PD changes only every 4th step, the
    250 Hz outer PI (offset 1 ms) only at steps 4, 20, 36, ...; both engines agree there too."""
    d = multirate()
    a = d.simulate(0.1, step=2.5e-4, output_step=2.5e-4)
    b = d.simulate(0.1, step=2.5e-4, output_step=2.5e-4, engine="stepwise")
    assert len(a.time) == 401
    assert np.max(np.abs(a["pd.tau"] - b["pd.tau"])) < 1e-12
    k = np.arange(1, len(a.time))
    changed_pd = np.flatnonzero(np.diff(a["pd.tau"]) != 0) + 1
    changed_outer = np.flatnonzero(np.diff(a["outer.y"]) != 0) + 1
    assert len(changed_pd) > 50 and np.all(changed_pd % 4 == 0)
    assert len(changed_outer) > 5 and np.all(changed_outer % 16 == 4)
    assert k.size


def test_mass_spring_damper_matches_the_exact_solution():
    m, c, k, x0 = 2.0, 0.8, 50.0, 0.1
    d = Diagram("msd")
    d.add(MassSpringDamper("msd", m=m, c=c, k=k, x0=x0))
    r = d.simulate(3.0, step=1e-3)
    wn, zeta = np.sqrt(k / m), c / (2 * np.sqrt(k * m))
    wd = wn * np.sqrt(1 - zeta**2)
    t = r.time
    exact = x0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    assert np.max(np.abs(r["msd.x"] - exact)) < 1e-9  # RK4 at h = 1 ms, w_n = 5 rad/s
    assert r.unit("msd.x") == "m"


def test_discrete_pi_at_a_slower_rate_matches_python_control():
    """Continuous first-order plant (MSD without spring: velocity dynamics) at base step 0.1 ms,
    PI at 10 ms; reference: python-control's exact ZOH discretisation of the same loop."""
    m, c, Ts, kp, ki = 1.0, 2.0, 1e-2, 3.0, 5.0
    d = Diagram("pi_loop")
    d.add(MassSpringDamper("plant", m=m, c=c, k=0.0))
    d.add(DiscretePI("pi", sample_period=Ts, in_quantity=None, out_quantity=None, kp=kp, ki=ki))
    d.add(Step("ref", 0.0, 0.0, 1.0))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d.connect("ref.y", "pi.ref")
        d.connect("plant.v", "pi.meas")
        d.connect("pi.y", "plant.f")
    r = d.simulate(2.0, step=1e-4, output_step=Ts)
    plant = control.c2d(control.ss([[-c / m]], [[1 / m]], [[1.0]], [[0.0]]), Ts, method="zoh")
    # PI in state space: I[k+1] = I[k] + Ts e[k], u = kp e + ki I, e = r - y
    pi = control.ss([[1.0]], [[Ts]], [[ki]], [[kp]], Ts)
    loop = control.feedback(control.series(pi, plant), 1)
    n = len(r.time)
    resp = control.forced_response(loop, T=np.arange(n) * Ts, U=np.ones(n))
    assert np.max(np.abs(r["plant.v"] - resp.outputs)) < 1e-9


def sprung_rotor(sample_period: float | None, d_spring: float = 0.0) -> Diagram:
    """A network rotor on a causal spring (a PD law) through an audited adaptor: the coupling's work."""
    d = Diagram("osc")
    d.add(rotational.Inertia("rotor", J=0.01, w_start=1.0))
    d.add(rotational.TorqueToAngleAdaptor("coupling", energy=True))
    d.add(PDController("spring", kp=1.0, kd=d_spring, sample_period=sample_period))
    d.connect("rotor.flange_b", "coupling.flange")
    d.connect("coupling.phi", "spring.phi")
    d.connect("coupling.w", "spring.w")
    d.connect("spring.tau", "coupling.tau")
    return d


def test_an_integrated_coupling_does_the_work_the_rotor_receives():
    r = sprung_rotor(None, d_spring=0.002).simulate(2.0, step=1e-3)
    ke = 0.5 * 0.01 * r["rotor.w"] ** 2
    # the only torque on the rotor comes through the coupling: its work = the change of kinetic energy
    assert float(r["coupling.work_coupling"][-1]) == pytest.approx(float(ke[-1] - ke[0]), rel=1e-4)


def test_a_held_coupling_creates_energy_that_both_engines_book_alike():
    """The spring sampled at 1 ms (a co-simulation split): the pair gains energy; the compiled and
    the stepwise engine book the coupling's work alike, and it is the rotor's change of energy."""
    created = []
    for h in (2e-4, 1e-4):
        d = sprung_rotor(1e-3)
        a = d.simulate(2.0, step=h, engine="compiled")
        b = d.simulate(2.0, step=h, engine="stepwise")
        work = float(a["coupling.work_coupling"][-1])
        assert work == pytest.approx(float(b["coupling.work_coupling"][-1]), rel=1e-9)
        ke = 0.5 * 0.01 * a["rotor.w"].ravel() ** 2
        assert work == pytest.approx(ke[-1] - ke[0], rel=1e-6)
        pe = 0.5 * a["coupling.phi"].ravel() ** 2
        created.append((ke[-1] + pe[-1]) - (ke[0] + pe[0]))
    assert created[0] > 0 and created[1] > 0


def test_implicit_method_on_a_stiff_contact_like_spring():
    d = Diagram("stiff")
    d.add(MassSpringDamper("msd", m=1e-3, c=0.05, k=1e6, x0=1e-3))
    with pytest.raises(DivergenceError, match="msd"):
        d.simulate(0.2, step=1e-4)  # RK4 beyond its stability limit (w h = 3.2) overflows
    r = d.simulate(0.05, step=1e-4, method="implicit")
    assert abs(r["msd.x"][-1]) < 1e-4 and np.all(np.isfinite(r["msd.x"]))


def test_output_step_records_less():
    d = multirate()
    r = d.simulate(2.0, step=2.5e-4, output_step=0.02)
    assert len(r.time) == 101 and r.time[-1] == pytest.approx(2.0)
    _ = Torque


def test_native_code_gives_the_vm_result_and_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("JOINTSIM_CACHE", str(tmp_path))
    d = multirate()
    vm = d.simulate(0.5, step=2.5e-4)
    cold = d.simulate(0.5, step=2.5e-4, native=True)
    warm = d.simulate(0.5, step=2.5e-4, native=True)
    assert cold.info["native"] and cold.info["cached"] is False and warm.info["cached"] is True
    assert np.max(np.abs(cold["plant.phi"] - vm["plant.phi"])) < 1e-12
    assert len(list(tmp_path.glob("js_*.so"))) >= 1


def test_symplectic_euler_keeps_an_undamped_oscillator_bounded_where_euler_grows():
    # semi-implicit Euler moves the position with the new velocity (x' = v is found symbolically):
    # its energy oscillates within O(h w) of the truth; explicit Euler's grows by (1 + (h w)^2) per step
    m, k, x0, h = 1.0, 400.0, 0.1, 1e-3  # w = 20 rad/s, h w = 0.02
    d = Diagram("osc")
    d.add(MassSpringDamper("msd", m=m, c=0.0, k=k, x0=x0))

    def energy(r):
        return 0.5 * m * r["msd.v"] ** 2 + 0.5 * k * r["msd.x"] ** 2

    e0 = 0.5 * k * x0**2
    sym = d.simulate(20.0, step=h, method="symplectic")
    eul = d.simulate(20.0, step=h, method="euler")
    assert np.max(np.abs(energy(sym) / e0 - 1)) < 0.03
    assert energy(eul)[-1] / e0 > 2.0  # (1 + 4e-4)^20000 ~ e^8
    wd = np.sqrt(k / m)  # and it still oscillates at the right frequency
    zero_crossings = np.flatnonzero(np.diff(np.sign(sym["msd.x"])) != 0)
    assert abs(len(zero_crossings) - 2 * 20.0 * wd / (2 * np.pi)) <= 2
    stepwise = d.simulate(2.0, step=h, method="symplectic", engine="stepwise")
    compiled = d.simulate(2.0, step=h, method="symplectic")
    assert np.max(np.abs(stepwise["msd.x"] - compiled["msd.x"])) <= 1e-12


def test_inlined_parameters_fold_the_values_and_rebuild_when_they_change():
    from jointsim.systems.layout import RunLayout, record_interval
    from jointsim.systems.master import cached_engine

    d = multirate()
    tunable = d.simulate(1.0, step=2.5e-4)
    inlined = d.simulate(1.0, step=2.5e-4, inline_parameters=True)
    assert inlined.info["inline_parameters"] is True
    assert np.max(np.abs(inlined["plant.phi"] - tunable["plant.phi"])) < 1e-12
    plan = d.plan(2.5e-4)
    rec = record_interval(None, plan.step, plan.hyperperiod, 4000)
    ops = [cached_engine(RunLayout(plan), "rk4", rec, False, inline).hyper.n_instructions()
           for inline in (False, True)]
    assert ops[1] < ops[0]  # the constants were folded
    d.set("pd.kp", 6.0)  # a new value: the inlined engine must not be the old one
    stiffer = d.simulate(1.0, step=2.5e-4, inline_parameters=True)
    assert np.max(np.abs(stiffer["plant.phi"] - d.simulate(1.0, step=2.5e-4)["plant.phi"])) < 1e-12
    assert np.max(np.abs(stiffer["plant.phi"] - inlined["plant.phi"])) > 1e-3
    with pytest.raises(ValueError, match="inline_parameters needs the compiled engine"):
        d.simulate(0.1, step=2.5e-4, engine="stepwise", inline_parameters=True)


@pytest.mark.parametrize("engine", ["compiled", "stepwise"])
def test_a_stopped_run_keeps_the_complete_state_of_its_last_record(engine):
    from jointsim.systems.layout import RunLayout

    d = Diagram("stiff")
    d.add(MassSpringDamper("msd", m=1e-3, c=0.05, k=1e6, x0=1e-3))
    with pytest.raises(DivergenceError) as err:
        d.simulate(0.2, step=1e-4, output_step=1e-4, engine=engine)  # RK4 beyond its stability limit
    partial = err.value.result
    lay = RunLayout(d.plan(1e-4))
    x = lay.xc["msd"].start + lay.plan.blocks["msd"].model.x_layout.slices["x"].start
    assert partial.final_state is not None and len(partial.final_state) == lay.X.size
    assert partial.final_state[x] == partial["msd.x"][-1] and np.isfinite(partial["msd.x"]).all()
    assert partial.final_state[0] == round(partial.time[-1] / 1e-4)  # the step index of that record


def test_unrecorded_states_stay_out_of_the_history():
    from jointsim.experiments import collision
    from jointsim.systems.layout import RunLayout

    d = collision.build(t_end=0.01)
    lay = RunLayout(d.plan(None))
    r = d.simulate(t_end=0.01)
    assert "pg.buffer" not in r.signals and "pg.f_mean" in r.signals and "pg.c" in r.signals
    assert lay.recorded.size < lay.X.size - 200  # the 10 ms window's ring buffer (4 x 50 values)
    assert r.final_state is not None and r.final_state.size == lay.X.size


@pytest.mark.parametrize("method, order, steps", [("heun", 2, (4e-3, 2e-3)), ("rk3", 3, (8e-3, 4e-3))])
def test_an_added_method_converges_at_its_order_and_the_engines_agree(method, order, steps):
    """Methods added as one class each in systems/integrators.py (Heun; Kutta's RK3): the error on
    the mass-spring-damper falls 2^order-fold when h halves, and the stepwise engine runs them to the
    same numbers."""
    m, c, k, x0 = 1.0, 0.4, 25.0, 0.1
    wn, zeta = np.sqrt(k / m), c / (2 * np.sqrt(k * m))
    wd = wn * np.sqrt(1 - zeta**2)
    errors = []
    for h in steps:
        d = Diagram("msd")
        d.add(MassSpringDamper("msd", m=m, c=c, k=k, x0=x0))
        r = d.simulate(2.0, step=h, method=method)
        t = r.time
        exact = x0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
        errors.append(np.max(np.abs(r["msd.x"] - exact)))
    assert 0.875 * 2**order < errors[0] / errors[1] < 1.125 * 2**order
    stepwise = d.simulate(2.0, step=steps[1], method=method, engine="stepwise")
    assert np.max(np.abs(stepwise["msd.x"] - r["msd.x"])) < 1e-12


def test_run_parameters_are_a_context_the_diagram_stays_unchanged():
    """simulate(params=...) gives bit for bit what Diagram.set would, in both engines and with
    inlined parameters, and leaves the built diagram as it was (sweeps reuse it)."""
    from jointsim.components.block import ModelError
    from jointsim.experiments import rotor_pd

    d = rotor_pd.build()
    before = d.simulate(t_end=0.2)
    params = {"pd.kp": 3.5, "plant.phi0": 0.1}
    for options in ({}, {"engine": "stepwise"}, {"inline_parameters": True}):
        ran = d.simulate(t_end=0.2, params=params, **options)
        ref = rotor_pd.build()
        for path, value in params.items():
            ref.set(path, value)
        expected = ref.simulate(t_end=0.2, **options)
        assert np.array_equal(ran["plant.phi"], expected["plant.phi"]), options
        assert ran.info["params"] == params
    assert float(d._leaf_block("pd").values["kp"]) == float(rotor_pd.build()._leaf_block("pd").values["kp"])
    assert np.array_equal(d.simulate(t_end=0.2)["plant.phi"], before["plant.phi"])
    with pytest.raises(ModelError, match="no parameter 'kpp'"):
        d.simulate(t_end=0.2, params={"pd.kpp": 1.0})
    with pytest.raises(ModelError, match="must be > 0"):
        d.simulate(t_end=0.2, params={"plant.J": -1.0})


def test_engines_are_cached_by_content_and_run_each_diagrams_own_values(monkeypatch):
    """Issue 16: two diagrams built alike share one compiled engine (keyed by their equations, not
    by object identity), and each run still uses its own diagram's parameters and start states."""
    from jointsim.systems import master

    built = []
    original = master.CompiledEngine.__init__

    def counting(self, *args, **kwargs):
        built.append(1)
        original(self, *args, **kwargs)

    monkeypatch.setattr(master, "_ENGINES", master.OrderedDict())
    monkeypatch.setattr(master.CompiledEngine, "__init__", counting)
    first, second = multirate(), multirate()
    second.set("plant.J", 0.02)
    second.set("plant.phi0", 0.1)
    a = first.simulate(1.0, step=2.5e-4)
    b = second.simulate(1.0, step=2.5e-4)
    assert len(built) == 1  # the second diagram reused the first one's engine
    assert b["plant.phi"][0] == 0.1 and a["plant.phi"][0] == 0.0
    master._ENGINES.clear()
    fresh = second.simulate(1.0, step=2.5e-4)  # its own engine, built for it alone
    assert len(built) == 2
    assert np.array_equal(fresh["plant.phi"], b["plant.phi"])
    assert np.max(np.abs(a["plant.phi"] - b["plant.phi"])) > 1e-3
    other = multirate()
    other.items["pd"] = PDController("pd", sample_period=2e-3, kp=3.0, kd=0.1)  # other equations: a new engine
    other.simulate(0.1, step=2.5e-4)
    assert len(built) == 3
