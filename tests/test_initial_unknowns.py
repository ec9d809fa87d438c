"""``InitialUnknowns`` of every FMU of the registry, FMI 2.0 and 3.0 (fmu_common.initial_unknowns).

What each output really depends on in initialization mode is read from the built FMU: in
initialization mode (every output is computed when read there, fmu_common.core) each parameter
and input is changed alone, at generic points, and the outputs that change are recorded. That
must be exactly what the modelDescription declares, in each version's own encoding: FMI 2.0
``<InitialUnknowns><Unknown index= dependencies=>`` with 1-based ScalarVariable indices
(section 2.2.8), FMI 3.0 ``<InitialUnknown valueReference= dependencies=>`` with value
references (section 2.4.8). The generic points are the ones the build derives the XML at; at
other points (other seeds) no output may depend on a known the XML leaves out.
"""
from __future__ import annotations

import ctypes
import importlib
import zipfile
from xml.etree import ElementTree as ET

import pytest

from conftest import require_fmu, require_fmu3
from fmu_common import initial_unknowns
from orchestrator import build
from orchestrator.master.fmi import Fmu

NAMES = tuple(build.FMUS)


def slave(name):
    """An in-process instance of the FMU's slave class (decides which probes the model takes)."""
    script, _ = build.FMUS[name]
    module = importlib.import_module(script.removesuffix(".py").replace("/", "."))
    return getattr(module, name)(instance_name="probe")


def declared(path, version: str) -> dict:
    """``{output: {known}}`` as the modelDescription declares it, read as the standard says."""
    with zipfile.ZipFile(path) as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
    variables = list(root.find("ModelVariables"))
    structure = root.find("ModelStructure")
    if version == "2":
        rows = structure.findall("InitialUnknowns/Unknown")
        name_of = {str(i): v.get("name") for i, v in enumerate(variables, start=1)}
        key = "index"
    else:
        rows = structure.findall("InitialUnknown")
        name_of = {v.get("valueReference"): v.get("name") for v in variables}
        key = "valueReference"
    out = {}
    for row in rows:
        assert row.get("dependencies") is not None, "no dependencies: 'depends on every known'"
        out[name_of[row.get(key)]] = {name_of[ref] for ref in row.get("dependencies").split()}
    return out


class InitializationMode:
    """An FMU instance held in initialization mode, its outputs read in one call."""

    def __init__(self, path, name, outputs):
        self.fmu = Fmu(path, name)
        self.fmu.setup(0.0, None)
        self.set_real, _, self.get_real = self.fmu.fast_calls()
        self.n = len(outputs)
        self.vr = self.fmu.value_references(outputs)
        self.values = (ctypes.c_double * self.n)()
        self.one = (ctypes.c_double * 1)()

    def set(self, name, value):
        self.one[0] = value
        assert self.set_real(self.fmu.component, self.fmu.value_references([name]), 1,
                             ctypes.addressof(self.one)) <= 1

    def outputs(self):
        assert self.get_real(self.fmu.component, self.vr, self.n,
                             ctypes.addressof(self.values)) <= 1
        return tuple(self.values)

    def close(self):
        self.fmu.close()


def observed(path, name, points) -> dict:
    """``{output: {known}}``: what changes the outputs of the built FMU in initialization mode,
    each known changed alone at each point (only to values the model accepts there)."""
    model = slave(name)
    outputs = [spec.name for spec in model.OUTPUTS]
    found = {o: set() for o in outputs}
    fmu = InitializationMode(path, name, outputs)
    try:
        for point in points:
            for known, value in point.items():
                fmu.set(known, value)
            assert initial_unknowns.evaluate(model, point) is not None
            base = fmu.outputs()
            for known, value in point.items():
                for moved in initial_unknowns.probes(value):
                    if initial_unknowns.evaluate(model, {**point, known: moved}) is None:
                        continue
                    fmu.set(known, moved)
                    for output, a, b in zip(outputs, base, fmu.outputs()):
                        if a != b and not (a != a and b != b):
                            found[output].add(known)
                fmu.set(known, value)
                setattr(model, known, value)   # (a record's field is no dict entry)
    finally:
        fmu.close()
    return found


@pytest.fixture(scope="module")
def build_points():
    """The generic points the build derives the XML at, per FMU."""
    return {name: initial_unknowns.generic_points(slave(name)) for name in NAMES}


@pytest.mark.parametrize("version", ["2", "3"])
@pytest.mark.parametrize("name", NAMES)
def test_initial_unknowns_are_what_the_fmu_computes_in_initialization_mode(
        fmu_dir, fmu3_dir, build_points, name, version):
    path = require_fmu(fmu_dir, name) if version == "2" else require_fmu3(fmu3_dir, name)
    xml = declared(path, version)
    assert sorted(xml) == sorted(spec.name for spec in slave(name).OUTPUTS)  # every output
    seen = observed(path, name, build_points[name])
    for output in xml:
        print(f"{name} (FMI {version}) {output}: {sorted(xml[output]) or '-'}")
    assert seen == xml


def test_the_loop_has_no_algebraic_loop_at_initialisation(fmu_dir):
    """What a host sees: the controller's command does not depend on its inputs, so plant ->
    controller -> plant is no loop (OMSimulator reported one in every loop without them)."""
    plant = declared(require_fmu(fmu_dir, "AgcPlant"), "2")
    for controller in build.CONTROLLERS.values():
        command = declared(require_fmu(fmu_dir, controller), "2")["v"]
        assert command == set(), (controller, command)
    assert plant["x_m"] == {"x_start", "x_quantum", "x_noise", "sensor_seed"}
    assert plant["u"] == {"v", "m_r", "b_r", "m_l", "b_l"}   # the dead zone: feedthrough of v


@pytest.mark.parametrize("name", NAMES)
def test_no_output_depends_on_a_known_the_xml_leaves_out(fmu_dir, name):
    """At points the build never saw (three other seeds), in process: nothing new."""
    xml = declared(require_fmu(fmu_dir, name), "2")
    model = slave(name)
    for seed in (1, 2, 3):
        found = initial_unknowns.initial_dependencies(model, count=12, seed=seed)
        missing = {o: set(k) - xml[o] for o, k in found.items() if set(k) - xml[o]}
        assert not missing, (seed, missing)
