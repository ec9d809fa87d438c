"""orchestrator.archives.ssp: the exported archive is valid SSP 1.0 and says what the system is."""
import io
import json
import zipfile
from xml.etree import ElementTree as ET

import pytest
from fmpy import read_model_description
from fmpy.ssp.ssd import read_ssd

from conftest import require_fmu
from orchestrator.archives import ssp
from orchestrator.master.fmi import CosimError
from orchestrator.master.system import AGC_WIRING, agc_system

NS = ssp.NS


@pytest.fixture
def archive(fmu_dir, p_controller_fmu, tmp_path):
    system = agc_system(require_fmu(fmu_dir, "AgcPlant"), p_controller_fmu,
                        plant_start={"F_c": 3250.0}, controller_start={"Kp": 1500.0})
    path = ssp.export_ssp(system, tmp_path / "loop.ssp", stop_time=2.0, step_size=5e-4,
                          inputs={"controller.x_ref": 5e-4})
    return path, system


def ssd(path):
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("SystemStructure.ssd"))


def parameters(path, name):
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read(f"resources/{name}.ssv"))
    return {p.get("name"): float(p.find("ssv:Real", NS).get("value"))
            for p in root.iterfind("ssv:Parameters/ssv:Parameter", NS)}


def test_archive_validates_against_the_ssp_1_0_schemas(archive):
    path, _ = archive
    assert ssp.validate(path) == []
    system = read_ssd(str(path))   # fmpy's reader, which validates the SSD itself
    assert {c.name for c in system.system.elements} == {"plant", "controller"}


def test_archive_holds_each_fmu_with_its_start_values(archive):
    """The plant (this project's FMU layer) carries its start values as its own, so a host
    applying no parameter set runs them; the stand-in (plain pythonfmu) is kept unchanged."""
    path, system = archive
    with zipfile.ZipFile(path) as z:
        plant = system.components["plant"].path
        packed = zipfile.ZipFile(io.BytesIO(z.read(f"resources/plant-{plant.name}")))
        assert json.loads(packed.read(f"resources/{ssp.START_VALUES_FILE}")) == {"F_c": 3250.0}
        md = ET.fromstring(packed.read("modelDescription.xml"))
        start = {v.get("name"): v[0].get("start") for v in md.iter("ScalarVariable")}
        assert float(start["F_c"]) == 3250.0 and float(start["F_s"]) == 3500.0
        original = zipfile.ZipFile(plant)
        for name in original.namelist():
            if name != "modelDescription.xml":
                assert packed.read(name) == original.read(name), name
        controller = system.components["controller"].path
        assert z.read(f"resources/{controller.name}") == controller.read_bytes()


def test_connections_connectors_and_units(archive):
    path, system = archive
    root = ssd(path)
    assert root.get("version") == "1.0"
    connections = {(c.get("startElement") + "." + c.get("startConnector"),
                    c.get("endElement") + "." + c.get("endConnector"))
                   for c in root.iterfind(".//ssd:Connection", NS)}
    assert connections == set(AGC_WIRING)
    plant = root.find(".//ssd:Component[@name='plant']", NS)
    md = read_model_description(str(system.components["plant"].path))
    connected = {target.split(".", 1)[1] for _, target in AGC_WIRING
                 if target.startswith("plant.")}
    for var in md.modelVariables:
        c = plant.find(f"ssd:Connectors/ssd:Connector[@name='{var.name}']", NS)
        if var.causality == "output" or var.name in connected:
            assert c.get("kind") == var.causality
            assert c.find("ssc:Real", NS).get("unit") == var.unit
        else:   # an unconnected input is no connector (fmpy's runner would set it to 0)
            assert c is None, var.name
    assert root.find("ssd:System/ssd:Connectors", NS) is None
    units = {u.get("name"): u.find("ssc:BaseUnit", NS).attrib
             for u in root.iterfind("ssd:Units/ssc:Unit", NS)}
    assert units["Pa"] == {"kg": "1", "m": "-1", "s": "-2"}
    assert units["m/s"] == {"m": "1", "s": "-1"}


def test_parameter_values_and_default_experiment(archive):
    path, _ = archive
    plant, controller = parameters(path, "plant"), parameters(path, "controller")
    assert plant["F_c"] == 3250.0 and plant["F_s"] == 3500.0   # a --set value, then defaults
    assert controller == {"Kp": 1500.0, "v_max": 10.0, "x_ref": 5e-4}
    root = ssd(path)
    for comp in root.iterfind(".//ssd:Component", NS):
        binding = comp.find("ssd:ParameterBindings/ssd:ParameterBinding", NS)
        assert binding.get("source") == f"resources/{comp.get('name')}.ssv"
    experiment = root.find("ssd:DefaultExperiment", NS)
    assert float(experiment.get("stopTime")) == 2.0
    fixed = experiment.find(".//osp:FixedStepAlgorithm", NS)
    assert float(fixed.get("baseStepSize")) == 5e-4


def test_missing_fmu_and_bad_start_value(fmu_dir, p_controller_fmu, tmp_path):
    system = agc_system(tmp_path / "AgcPlant.fmu", p_controller_fmu)
    with pytest.raises(CosimError, match="not found"):
        ssp.export_ssp(system, tmp_path / "x.ssp")
    system = agc_system(require_fmu(fmu_dir, "AgcPlant"), p_controller_fmu,
                        plant_start={"F_cc": 1.0})
    with pytest.raises(CosimError, match="no variable 'F_cc'"):
        ssp.export_ssp(system, tmp_path / "x.ssp")


def test_libcosim_loads_and_runs_it(archive):
    """libcosim applies the parameter sets and steps the loop."""
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    path, _ = archive
    execution = CosimExecution.from_ssp_file(ssp_path=str(path))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    slaves = {s.name.decode(): s.index for s in execution.slave_infos()}
    assert set(slaves) == {"plant", "controller"}
    assert execution.simulate_until(target_time=int(0.2e9))
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(slaves["plant"])}
    x, f_c = observer.last_real_values(slaves["plant"], [refs["x"], refs["F_c"]])
    assert f_c == 3250.0
    assert 0.0 < x < 5e-4   # the controller, started on x_ref = 0.5 mm, drives the piston out


def test_the_system_carries_openmodelica_s_fixed_step_master(archive):
    """OMSimulator's importer needs it, as the System's last child, with literal prefixes."""
    path, _ = archive
    with zipfile.ZipFile(path) as z:
        text = z.read("SystemStructure.ssd").decode()
    assert f'xmlns:oms="{NS["oms"]}"' in text
    system = ssd(path).find("ssd:System", NS)
    assert list(system)[-1].tag == f"{{{NS['ssd']}}}Annotations"
    master = system.find("ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/"
                         "oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", NS)
    assert master.attrib == {"description": "oms-ma", "stepSize": "0.0005",
                             "relativeTolerance": "0.0001"}
    assert "<ssd:Annotations>" in text and "<oms:FixedStepMaster " in text


def test_an_event_at_t_0_is_a_start_value_and_later_ones_are_warned(fmu_dir, tmp_path,
                                                                    caplog):
    """The controllers start on the measured position, so the set-point step at t = 0 is the
    input's start value (every host runs it); the load step at 2.5 s stays an event, for ecos
    and libcosim, and the export says which hosts run none."""
    system = agc_system(require_fmu(fmu_dir, "AgcPlant"), require_fmu(fmu_dir, "PidController"))
    events = [(0.0, "controller.x_ref", 5e-4), (2.5, "plant.F_load", 2e5)]
    path = ssp.export_ssp(system, tmp_path / "loop.ssp", stop_time=5.0, inputs={
        "controller.x_ref": 0.0}, events=events)
    assert parameters(path, "controller")["x_ref"] == 5e-4
    with zipfile.ZipFile(path) as z:
        packed = zipfile.ZipFile(io.BytesIO(z.read("resources/controller-PidController.fmu")))
        assert json.loads(packed.read(f"resources/{ssp.START_VALUES_FILE}")) == {"x_ref": 5e-4}
    osp = json.loads(ssp.scenario_path(path).read_text())
    assert [(e["time"], e["model"], e["variable"]) for e in osp["events"]] == \
        [(2.5, "plant", "F_load")]
    scenario = ssd(path).find(".//ecos:Scenario", NS)
    assert [v.get("id") for v in scenario.iter(f"{{{NS['ecos']}}}variable")] == ["plant::F_load"]
    assert "1 timed events (plant.F_load)" in caplog.text
    assert "OMSimulator and fmpy's SSP runner" in caplog.text


def test_an_input_read_at_initialisation_keeps_its_t_0_event(fmu_dir, tmp_path):
    """The plant's dead-zone output u depends on v in initialization mode: a step of v at
    t = 0 is not its start value, so it stays an event."""
    from fmpy import read_model_description as describe

    plant = describe(str(require_fmu(fmu_dir, "AgcPlant")))
    assert ssp.split_events([(0.0, "plant.v", 1.0), (0.0, "plant.F_load", 5.0)], 1e-3,
                            {"plant": plant}) == ({"plant.F_load": 5.0}, [(0.0, "plant.v", 1.0)])


def test_fmi3_archives_have_connectors_and_typed_parameter_values(fmu3_dir, tmp_path):
    """FMI 3 variables are Float64: connectors ssc:Real, parameter values ssv:Real (the
    exporter took only "Real" and wrote empty Connectors and ssv:String values)."""
    from conftest import require_fmu3

    system = agc_system(require_fmu3(fmu3_dir, "AgcPlant"),
                        require_fmu3(fmu3_dir, "AdaptiveBacksteppingController"),
                        plant_start={"F_c": 3250.0})
    path = ssp.export_ssp(system, tmp_path / "loop3.ssp", inputs={"controller.x_ref": 5e-4})
    assert ssp.validate(path) == []
    read_ssd(str(path))
    root = ssd(path)
    for name in ("plant", "controller"):
        connectors = root.findall(f".//ssd:Component[@name='{name}']/ssd:Connectors/"
                                  "ssd:Connector", NS)
        assert connectors and all(c.find("ssc:Real", NS) is not None for c in connectors)
    with zipfile.ZipFile(path) as z:
        ssv = ET.fromstring(z.read("resources/controller.ssv"))
        packed = zipfile.ZipFile(io.BytesIO(z.read(
            "resources/plant-AgcPlant.fmu")))
        md = ET.fromstring(packed.read("modelDescription.xml"))
    typed = {t.tag.split("}")[1] for p in ssv.iterfind(".//ssv:Parameter", NS) for t in p}
    assert typed == {"Real"}
    assert parameters(path, "controller")["x_ref"] == 5e-4
    start = {v.get("name"): v.get("start") for v in md.find("ModelVariables")}
    assert float(start["F_c"]) == 3250.0   # the FMI 3 start, on the variable itself


@pytest.mark.parametrize("name", ["Agc Loop", "1loop", "loop-1"])
def test_names_hosts_cannot_take_are_refused(fmu_dir, p_controller_fmu, tmp_path, name):
    system = agc_system(require_fmu(fmu_dir, "AgcPlant"), p_controller_fmu)
    with pytest.raises(CosimError, match="letters, digits and '_'"):
        ssp.export_ssp(system, tmp_path / "x.ssp", name=name)
