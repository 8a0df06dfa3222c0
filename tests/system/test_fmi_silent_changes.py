"""FMI and SSP: nothing changes a result silently (issue 29). Each case on FMUs the tests build."""

from __future__ import annotations

import warnings

import fmpy
import numpy as np
import pytest
from jointsim.components.block import ModelError
from jointsim.fmus import FMUBlock
from jointsim.fmus.reference_fmus import build_reference_fmu
from jointsim.systems import Diagram

from jointsim.cli import main


@pytest.fixture(scope="module")
def ending(tmp_path_factory):
    out = tmp_path_factory.mktemp("ending")
    return {v: build_reference_fmu("rotor", out, fmi_version=v) for v in (2, 3)}


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_the_step_an_fmu_completes_before_ending_the_run_is_recorded(ending, version, coupling):
    """Like Reference Stair: the step 0.5 -> 0.501 s completes, then the FMU asks to end (FMI 3
    terminateSimulation with OK, FMI 2 Discard + fmi2Terminated + lastSuccessfulTime 0.501 s). The last
    record is that step's end with its outputs, as fmpy has it (it was the sample before)."""
    params = {"end_after": 0.5005, "phi0": 0.3}
    d = Diagram("ends")
    d.add(FMUBlock("fmu", ending[version], input_defaults=True, **params))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = d.simulate(t_end=1.0, step=1e-3, coupling=coupling)
    ref = fmpy.simulate_fmu(str(ending[version]), stop_time=1.0, output_interval=1e-3, start_values=params,
                            output=["phi"])
    assert r.time[-1] == pytest.approx(0.501) and ref["time"][-1] == pytest.approx(0.501)
    assert len(r.time) == len(ref["time"]) == 502  # 0 .. 0.501 s: the completed step's sample is there
    # fmpy's communication steps are differences of its times (round-off in the last bit of h)
    assert np.allclose(np.ravel(r["fmu.phi"]), ref["phi"], rtol=0, atol=1e-12) and float(r["fmu.phi"][-1]) != 0.3
    assert "after completing the step to t = 0.501 s" in r.info["ended_early"]


def test_an_end_between_two_records_is_recorded_at_its_time(ending):
    d = Diagram("ends")
    d.add(FMUBlock("fmu", ending[2], input_defaults=True, end_after=0.5005, phi0=0.3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = d.simulate(t_end=1.0, step=1e-3, output_step=1e-2)
    assert list(np.round(r.time[-3:], 9)) == [0.49, 0.5, 0.501]


def test_an_fmu_refused_step_still_ends_before_it(ending):
    """terminate_at: a step beyond that time is refused (not taken): the run ends at its start."""
    d = Diagram("ends")
    d.add(FMUBlock("fmu", ending[2], input_defaults=True, terminate_at=0.5))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = d.simulate(t_end=1.0, step=1e-3)
    assert r.time[-1] == pytest.approx(0.5) and "in the step from t = 0.5 s" in r.info["ended_early"]


def test_the_cli_takes_the_run_from_the_fmus_default_experiment(ending, tmp_path, capsys):
    assert main(["run", str(ending[2]), "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert "t_end 2 s, step 0.001 s from the FMU's DefaultExperiment" in err
    data = np.load(tmp_path / "o" / "result.npz")
    assert data["time"][-1] == pytest.approx(2.0) and data["time"][1] == pytest.approx(1e-3)
    assert main(["run", str(ending[2]), "--t-end", "0.5", "--out", str(tmp_path / "p")]) == 0
    assert "step 0.001 s from the FMU's DefaultExperiment" in capsys.readouterr().err
    assert np.load(tmp_path / "p" / "result.npz")["time"][-1] == pytest.approx(0.5)


# ---- SSP: every construct that changes numbers is read, the rest refused -------------------------
SSD_HEAD = ('<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription '
            'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
            'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
            'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
            'xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping" version="1.0" name="loop">\n')


def _ssp(tmp_path, fmu_dir, connection_tau: str = "", rotor_binding: str = "", extra_files=None,
         tau_units: tuple[str, str] = ("", ""), extra: str = "", j_unit: str = "") -> str:
    """rotor + PD (reference FMUs) as an SSP; ``connection_tau`` goes inside the pd.tau -> rotor.tau
    connection, ``rotor_binding`` inside the rotor's ssd:ParameterBindings."""
    import zipfile

    def real(unit: str) -> str:
        return f'<ssc:Real unit="{unit}"/>' if unit else "<ssc:Real/>"

    ssd = SSD_HEAD + f"""  <ssd:System name="loop">
    <ssd:Elements>
      <ssd:Component name="rotor" source="resources/rotor.fmu" type="application/x-fmu-sharedlibrary">
        <ssd:Connectors><ssd:Connector name="tau" kind="input">{real(tau_units[1])}</ssd:Connector>
          <ssd:Connector name="phi" kind="output"/><ssd:Connector name="w" kind="output"/>
          <ssd:Connector name="J" kind="parameter">{real(j_unit)}</ssd:Connector></ssd:Connectors>
        <ssd:ParameterBindings>{rotor_binding}</ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="pd" source="resources/pd.fmu" type="application/x-fmu-sharedlibrary">
        <ssd:Connectors><ssd:Connector name="tau" kind="output">{real(tau_units[0])}</ssd:Connector>
          <ssd:Connector name="ref" kind="input"/><ssd:Connector name="phi" kind="input"/>
          <ssd:Connector name="w" kind="input"/></ssd:Connectors>
        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0"
          name="pd"><ssv:Parameters><ssv:Parameter name="ref"><ssv:Real value="1.0"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="pd" startConnector="tau" endElement="rotor" endConnector="tau">{connection_tau}
      </ssd:Connection>
      <ssd:Connection startElement="rotor" startConnector="phi" endElement="pd" endConnector="phi"/>
      <ssd:Connection startElement="rotor" startConnector="w" endElement="pd" endConnector="w"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:Units><ssc:Unit name="N.m"><ssc:BaseUnit kg="1" m="2" s="-2"/></ssc:Unit>
    <ssc:Unit name="N.cm"><ssc:BaseUnit kg="1" m="2" s="-2" factor="0.01"/></ssc:Unit>
    <ssc:Unit name="rad/s"><ssc:BaseUnit s="-1" rad="1"/></ssc:Unit>
    <ssc:Unit name="kg.m2"><ssc:BaseUnit kg="1" m="2"/></ssc:Unit></ssd:Units>{extra}
  <ssd:DefaultExperiment startTime="0" stopTime="0.5"/>
</ssd:SystemStructureDescription>
"""
    path = tmp_path / f"loop{len(list(tmp_path.iterdir()))}.ssp"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        zf.write(fmu_dir / "rotor_fmi2.fmu", "resources/rotor.fmu")
        zf.write(fmu_dir / "pd_fmi2.fmu", "resources/pd.fmu")
        for name, text in (extra_files or {}).items():
            zf.writestr(name, text)
    return str(path)


def _run_ssp(path: str) -> np.ndarray:
    from jointsim.fmus.ssp import from_ssp

    d = from_ssp(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.ravel(d.simulate(t_end=0.5, step=1e-3)["rotor.phi"])


def _run_blocks(fmu_dir, rotor: dict, pd: dict) -> np.ndarray:
    d = Diagram("loop")
    d.add(FMUBlock("rotor", fmu_dir / "rotor_fmi2.fmu", **rotor))
    d.add(FMUBlock("pd", fmu_dir / "pd_fmi2.fmu", input_defaults={"ref": 1.0}, **pd))
    d.connect("pd.tau", "rotor.tau")
    d.connect("rotor.phi", "pd.phi")
    d.connect("rotor.w", "pd.w")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.ravel(d.simulate(t_end=0.5, step=1e-3)["rotor.phi"])


def test_a_linear_transformation_on_a_connection_scales_it(fmu_dir, tmp_path):
    scaled = _run_ssp(_ssp(tmp_path, fmu_dir, '<ssc:LinearTransformation factor="2"/>'))
    doubled = _run_blocks(fmu_dir, {}, {"kp": 4.0, "kd": 0.2})  # tau = 2 (kp e - kd w): doubling is exact
    plain = _run_ssp(_ssp(tmp_path, fmu_dir))
    assert np.array_equal(scaled, doubled) and not np.array_equal(scaled, plain)


def test_parameters_from_an_external_ssv_with_a_mapping_and_units(fmu_dir, tmp_path):
    ssv = ('<?xml version="1.0"?><ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/'
           'SystemStructureParameterValues" xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
           'version="1.0" name="p"><ssv:Parameters><ssv:Parameter name="inertia"><ssv:Real value="20" '
           'unit="g.m2"/></ssv:Parameter></ssv:Parameters><ssv:Units><ssc:Unit name="g.m2"><ssc:BaseUnit kg="1" '
           'm="2" factor="0.001"/></ssc:Unit><ssc:Unit name="kg.m2"><ssc:BaseUnit kg="1" m="2"/></ssc:Unit>'
           '</ssv:Units></ssv:ParameterSet>')
    ssm = ('<?xml version="1.0"?><ssm:ParameterMapping xmlns:ssm="http://ssp-standard.org/SSP1/'
           'SystemStructureParameterMapping"><ssm:MappingEntry source="inertia" target="J"/></ssm:ParameterMapping>')
    binding = ('<ssd:ParameterBinding source="resources/rotor.ssv"><ssd:ParameterMapping '
               'source="resources/rotor.ssm"/></ssd:ParameterBinding>')
    # the rotor's J connector declares kg.m2, the SSV gives g.m2: 20 g.m2 = 0.02 kg.m2
    path = _ssp(tmp_path, fmu_dir, rotor_binding=binding, j_unit="kg.m2",
                extra_files={"resources/rotor.ssv": ssv, "resources/rotor.ssm": ssm})
    from jointsim.fmus.ssp import from_ssp

    assert from_ssp(path).items["rotor"].values["J"] == pytest.approx(0.02, rel=1e-15)  # was the FMU's 0.01
    assert np.array_equal(_run_ssp(path), _run_blocks(fmu_dir, {"J": 0.02}, {}))


def test_connector_units_are_converted_and_incompatible_ones_refused(fmu_dir, tmp_path):
    from jointsim.fmus.ssp import from_ssp

    converted = _run_ssp(_ssp(tmp_path, fmu_dir, tau_units=("N.m", "N.cm")))  # 1 N.m arrives as 100 N.cm
    assert np.array_equal(converted, _run_ssp(_ssp(tmp_path, fmu_dir, '<ssc:LinearTransformation factor="100"/>')))
    with pytest.raises(ModelError, match=r"unit mismatch: rotor.tau \[rad/s\] <- pd.tau \[N.m\]"):
        from_ssp(_ssp(tmp_path, fmu_dir, tau_units=("N.m", "rad/s")))


@pytest.mark.parametrize("construct, named", [
    ('<ssd:SignalDictionaries><ssd:SignalDictionary name="x"/></ssd:SignalDictionaries>', "ssd:SignalDictionaries"),
    ('<ssd:Enumerations><ssc:Enumeration name="e"/></ssd:Enumerations>', "ssd:Enumerations"),
])
def test_what_the_reader_does_not_read_is_refused_in_one_line(fmu_dir, tmp_path, construct, named):
    from jointsim.fmus.ssp import from_ssp

    with pytest.raises(ModelError, match=f"<{named}> is not supported by jointsim's SSP reader") as err:
        from_ssp(_ssp(tmp_path, fmu_dir, extra=construct))
    assert "\n" not in str(err.value)
    with pytest.raises(ModelError, match="EnumerationMappingTransformation> is not supported"):
        from_ssp(_ssp(tmp_path, fmu_dir, '<ssc:EnumerationMappingTransformation/>'))


def test_boolean_and_integer_mappings_map_their_entries():
    from jointsim.components.basic import ValueMap

    d = Diagram("maps")
    d.add(ValueMap("m", [(1.0, 3.0), (2.0, 7.0)]))
    model = d.items["m"].model
    assert [float(model.out(0, [], [u], [])) for u in (1.0, 2.0, 5.0)] == [3.0, 7.0, 5.0]  # unmapped: unchanged


# ---- the interface of an FMU that offers both -----------------------------------------------------
def _with_description(src, dst, edit) -> str:
    """A copy of the FMU ``src`` at ``dst`` with its modelDescription.xml passed through ``edit``."""
    import zipfile

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return str(dst)


def _both_interfaces(me: str, out) -> str:
    """The model-exchange reference FMU declaring a CoSimulation interface too (its binary has no
    doStep: choosing co-simulation for it fails, which shows which interface ran)."""
    import re

    def add_cosimulation(text: str) -> str:
        ident = re.search(r'<ModelExchange modelIdentifier="([^"]+)"', text).group(1)
        return text.replace("<ModelExchange", f'<CoSimulation modelIdentifier="{ident}"/>\n  <ModelExchange', 1)

    return _with_description(me, out / ("both_" + me.rsplit("/", 1)[-1]), add_cosimulation)


@pytest.mark.parametrize("version", [2, 3])
def test_model_exchange_can_be_chosen_for_an_fmu_that_offers_both(tmp_path, version):
    from jointsim.fmus.fmu_block import FMUError
    from jointsim.fmus.reference_fmus import build_reference_me_fmu

    me = str(build_reference_me_fmu(tmp_path, fmi_version=version))
    both = _both_interfaces(me, tmp_path)
    assert FMUBlock("b", both).fmi_type == "CoSimulation"  # fmpy's default too
    chosen = FMUBlock("b", both, fmi_type="ModelExchange")
    assert chosen.interface == "model exchange"

    def run(block: FMUBlock) -> np.ndarray:
        d = Diagram("ball")
        d.add(block)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = d.simulate(t_end=1.0, step=1e-3)
        return np.column_stack([r[n] for n in sorted(r.signals)])

    assert np.array_equal(run(chosen), run(FMUBlock("b", me)))
    with pytest.raises(FMUError, match="fmi_type CoSimulation asked, but the FMU offers ModelExchange only"):
        FMUBlock("b", me, fmi_type="CoSimulation")
    with pytest.raises(FMUError, match="fmi_type 'Scheduled' must be one of CoSimulation, ModelExchange"):
        FMUBlock("b", me, fmi_type="Scheduled")
    assert main(["run", both, "--fmi-type", "ModelExchange", "--t-end", "0.5", "--step", "1e-3",
                 "--out", str(tmp_path / "o")]) == 0


# ---- exported units: one per scalar, each declared once with its SI base ----------------------------
def test_exported_vector_parameters_carry_one_unit_per_element_and_units_their_base(tmp_path):
    from fmpy.model_description import read_model_description
    from jointsim.components.physics import ContactPlane
    from jointsim.experiments import joint_adaptive
    from jointsim.fmus.export import export_fmu

    path = export_fmu(joint_adaptive.build(), tmp_path / "ja.fmu", outputs=["link.phi"])
    md = read_model_description(str(path), validate=True)
    units = {v.name: v.unit for v in md.modelVariables if v.name.startswith("ctrl.K_nominal")}
    assert units == {"ctrl.K_nominal[0]": "N.m", "ctrl.K_nominal[1]": "N.m", "ctrl.K_nominal[2]": "N.m.s/rad",
                     "ctrl.K_nominal[3]": "N.m"}  # was "N.m, N.m, N.m.s/rad, N.m" on each, declared as a unit
    defined = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert all(b is not None for b in defined.values()) and "," not in "".join(defined)
    assert (defined["N.m.s/rad"].kg, defined["N.m.s/rad"].m, defined["N.m.s/rad"].s, defined["N.m.s/rad"].rad) == \
        (1, 2, -1, -1)
    assert {v.unit for v in md.modelVariables if v.unit} <= set(defined)
    assert ContactPlane("table").port("force_n").unit == "N"  # collision's table.force_n had none


# ---- any legal FMI name becomes a port, by one rule, without collisions ------------------------
def test_fmu_names_with_brackets_spaces_and_unicode_map_to_ports_and_keep_their_own_names(fmu_dir, tmp_path):
    from jointsim.fmus.fmu_block import port_name

    odd = _with_description(fmu_dir / "rotor_fmi2.fmu", tmp_path / "odd.fmu", lambda x: x.replace(
        'name="tau"', 'name="τ in"').replace('name="phi"', 'name="y[1]"').replace('name="w"', 'name="y_1"'))
    block = FMUBlock("fmu", odd, input_defaults=True, phi0=0.3)
    assert set(block.inputs) == {"tau_in"} and set(block.outputs_spec) == {"y_1", "y_1_2"}
    assert block.port_aliases == {"τ in": "tau_in", "y[1]": "y_1_2"}  # y_1 keeps its own name
    d = Diagram("odd")
    d.add(block)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = d.simulate(t_end=0.1, step=1e-3)
    assert float(r["fmu.y[1]"][0]) == 0.3 and float(r["fmu.y_1"][0]) == 0.0  # the angle and the speed
    assert np.array_equal(r["fmu.y[1]"], r["fmu.y_1_2"])
    for name, port in (("der(x)", "der_x"), ("motor speed", "motor_speed"), ("ω", "omega"), ("2x", "v2x"),
                       ("a.b[1]", "a.b_1")):
        assert port_name(name) == port


# ---- exported FMUs in initialisation mode ---------------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
def test_exported_outputs_follow_what_is_set_in_initialisation_mode(tmp_path, version):
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave
    from fmpy.model_description import read_model_description
    from jointsim.experiments import rotor_pd
    from jointsim.fmus.export import export_fmu

    path = export_fmu(rotor_pd.build(), tmp_path / "rotor.fmu", outputs=["plant.phi"], fmi_version=version)
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    init = {u.variable.name: {d.name for d in (u.dependencies or [])} for u in md.initialUnknowns}
    assert "plant.phi0" in init["plant.phi"]  # was declared with no dependencies at all
    unzipped = extract(str(path))
    cls = FMU2Slave if version == 2 else FMU3Slave
    token = md.guid if version == 2 else md.instantiationToken
    fmu = cls(guid=token, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="r")
    fmu.instantiate()
    if version == 2:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([vr["plant.phi0"]], [0.5])
        during = fmu.getReal([vr["plant.phi"]])[0]
    else:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.setFloat64([vr["plant.phi0"]], [0.5])
        during = fmu.getFloat64([vr["plant.phi"]])[0]
    fmu.exitInitializationMode()
    after = (fmu.getReal if version == 2 else fmu.getFloat64)([vr["plant.phi"]])[0]
    fmu.terminate()
    fmu.freeInstance()
    assert during == after == 0.5  # read 0.0 until exitInitializationMode before


BIG = 2**63 + 5  # beyond 2^53, a float64 rounds it to 2^63


@pytest.fixture(scope="module")
def u64(tmp_path_factory):
    """Reference FMI 3 FMUs with UInt64 variables (fmus/c): a nanosecond clock from ns0 = 2^63 + 5 and
    a relay y = u + 1, both exact in their 64 bits."""
    out = tmp_path_factory.mktemp("u64")
    return {m: build_reference_fmu(m, out, fmi_version=3) for m in ("clock64", "relay64")}


@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_64_bit_integers_travel_exactly_between_fmus_and_into_the_results(u64, coupling, tmp_path):
    """Issue 29 item 7: UInt64 2^63 + 5 came back as 2^63. Between two FMUs, in the records, in
    result.npz and result.csv the values are exact, and the FMU's own UInt64 start (ns0) is kept."""
    d = Diagram("u64")
    d.add(FMUBlock("clock", u64["clock64"]))
    d.add(FMUBlock("relay", u64["relay64"]))
    d.connect("clock.ns", "relay.u")
    r = d.simulate(t_end=0.005, step=0.001, coupling=coupling)
    ns = r["clock.ns"]
    assert ns.dtype == np.uint64 and [int(v) for v in ns] == [BIG + k for k in range(6)]
    lag = 1 if coupling == "jacobi" else 0  # Jacobi: the relay steps with the clock's value at t_k
    assert [int(v) for v in r["relay.y"][1:]] == [BIG + k + 1 - lag for k in range(1, 6)]
    saved = np.load(r.write(tmp_path / "r.npz"))
    assert [int(v) for v in saved["clock.ns"].ravel()] == [BIG + k for k in range(6)]
    rows = r.write(tmp_path / "r.csv").read_text().splitlines()
    column = rows[0].split(",").index("clock.ns[1]")
    assert [int(row.split(",")[column]) for row in rows[1:]] == [BIG + k for k in range(6)]


def test_a_64_bit_integer_beyond_2_53_into_a_float64_input_is_an_error_not_a_rounded_value(u64):
    from jointsim.components.basic import Gain
    from jointsim.components.ports import Integer
    from jointsim.components.sources import Constant
    from jointsim.systems.errors import SimulationError

    d = Diagram("lossy")
    d.add(FMUBlock("clock", u64["clock64"]))
    d.add(Gain("twice", k=2.0, quantity=Integer))
    d.connect("clock.ns", "twice.u")
    with pytest.raises(SimulationError, match=r"clock.ns = 9223372036854775813 is beyond 2\^53 and feeds twice"):
        d.simulate(t_end=0.003, step=0.001)
    d = Diagram("from_a_float")
    d.add(Constant("src", 1e17, quantity=Integer))
    d.add(FMUBlock("relay", u64["relay64"]))
    d.connect("src.y", "relay.u")
    with pytest.raises(SimulationError, match=r"UInt64 u = 1.*e\+17 is beyond 2\^53 and came as a float64"):
        d.simulate(t_end=0.003, step=0.001)


def test_a_64_bit_parameter_keeps_the_fmus_exact_start_and_takes_an_override_within_2_53(u64):
    from jointsim.systems.errors import SimulationError

    d = Diagram("clock")
    d.add(FMUBlock("clock", u64["clock64"]))
    assert int(d.simulate(t_end=0.002, step=0.001)["clock.ns"][0]) == BIG  # the start, not its float64
    assert [int(v) for v in d.simulate(t_end=0.002, step=0.001, params={"clock.ns0": 40.0})["clock.ns"]] == [40, 41, 42]
    with pytest.raises(SimulationError, match=r"UInt64 ns0 = 2e\+18 is beyond 2\^53 and came as a float64"):
        d.simulate(t_end=0.002, step=0.001, params={"clock.ns0": 2e18})


def test_an_isolated_fmu_refuses_a_64_bit_integer_it_cannot_carry_exactly(u64):
    from jointsim.systems.errors import SimulationError

    d = Diagram("isolated")
    d.add(FMUBlock("clock", u64["clock64"], isolate=True))
    with pytest.raises(SimulationError, match=r"UInt64 ns = 9223372036854775813 is beyond 2\^53.*float64 pipe"):
        d.simulate(t_end=0.002, step=0.001)


# ---- model exchange with discrete inputs ----------------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
def test_discrete_inputs_of_a_model_exchange_fmu_are_set_in_event_mode(tmp_path, version):
    """The ball's a_push [m/s2] is a discrete input (it failed at t = 0: set in continuous-time mode,
    which the FMU refuses, as the standard lets it): a step of it at 0.1 s is one input event, and the
    fall follows the piecewise-constant acceleration exactly (RK4 is exact for it)."""
    from jointsim.components.ports import Acceleration
    from jointsim.components.sources import Step
    from jointsim.fmus.reference_fmus import build_reference_me_fmu

    fmu = build_reference_me_fmu(tmp_path, fmi_version=version, discrete_input=True)
    d = Diagram("pushed")
    d.add(FMUBlock("ball", fmu))
    d.add(Step("push", t_step=0.1, before=0.0, after=2.0, quantity=Acceleration))
    d.connect("push.y", "ball.a_push")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = d.simulate(t_end=0.3, step=1e-3, coupling="jacobi")  # inputs from t_k for both versions' schedules
    g = 9.81
    h1, v1 = 1.0 - 0.5 * g * 0.1**2, -g * 0.1
    expected = h1 + v1 * 0.2 + 0.5 * (-g + 2.0) * 0.2**2
    assert float(r["ball.h"][-1]) == pytest.approx(expected, abs=1e-12)
    assert float(r["ball.v"][np.searchsorted(r.time, 0.1)]) == pytest.approx(v1, abs=1e-12)  # pushed from 0.1 s


@pytest.mark.parametrize("version", [2, 3])
def test_a_model_exchange_fmu_ending_in_a_time_event_keeps_the_interval_up_to_it(tmp_path, version):
    from jointsim.fmus.reference_fmus import build_reference_me_fmu

    fmu = build_reference_me_fmu(tmp_path, fmi_version=version, discrete_input=True)
    d = Diagram("ends")
    d.add(FMUBlock("ball", fmu, input_defaults={"a_push": 0.0}, t_end=0.2505))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = d.simulate(t_end=0.5, step=1e-3)
    assert r.time[-1] == pytest.approx(0.2505, abs=1e-12) and r.time[-2] == pytest.approx(0.25)
    assert float(r["ball.h"][-1]) == pytest.approx(1 - 0.5 * 9.81 * 0.2505**2, abs=1e-12)  # was dropped
    assert "in an event at t = 0.2505 s" in r.info["ended_early"]
