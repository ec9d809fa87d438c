"""A fresh process that drives the slave classes of the plant and the adaptive controller FMUs
of one folder in Python, on the FMUs' own modules (compiled or not), for ``test_records.py``:

    python tests/record_child.py FMU_DIR

prints, as JSON, which variables each slave holds as fields of its record (``_record``), which
of those its instance dict holds as well (none may), and the variables after a few loops: the
models' own check, the core's check, the full-state law (the core's check on record fields),
a restored FMU state, and the InitialUnknowns probe (which must put every variable back).
"""
from __future__ import annotations

import importlib
import json
import sys
import tempfile
from pathlib import Path
from xml.etree import ElementTree as ET

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent)]

DT = 1e-3
NAMES = ("AgcPlant", "AdaptiveBacksteppingController")


def slave_class(fmu: Path):
    """The slave class of ``fmu``, from its own script and its own bundled modules."""
    from fmpy import extract

    from orchestrator.master import isolation

    folder = Path(extract(str(fmu), unzipdir=tempfile.mkdtemp()))
    script = (folder / "resources" / "slavemodule.txt").read_text().strip()
    with isolation.own_modules(folder):
        module = importlib.import_module(script)
    name = ET.parse(folder / "modelDescription.xml").getroot().get("modelName")
    return getattr(module, name), folder / "resources"


def loop(classes, checked=True, steps=300, ctrl_values=None, plant_values=None):
    """The closed loop on fresh slaves; their variables at the end (repr, bit for bit)."""
    from fmu_harness import closed_loop, started_with_references

    (plant_cls, plant_res), (ctrl_cls, ctrl_res) = classes
    plant, pvr = started_with_references(plant_cls, plant_res, x_quantum=1e-7, x_noise=5e-8,
                                         p_L_noise=4e4, **(plant_values or {}))
    ctrl, cvr = started_with_references(ctrl_cls, ctrl_res, **(ctrl_values or {}))
    if not checked:
        plant._checks_own_results = ctrl._checks_own_results = False
    ctrl.set_real([cvr["x_ref"]], [5e-4])
    closed_loop(plant, pvr, ctrl, cvr, steps, DT)
    return plant, ctrl, {f"{who}.{k}": repr(v) for who, slave in (("plant", plant), ("ctrl", ctrl))
                         for k, v in slave._snapshot().items()}


def main(fmu_dir: str) -> None:
    from fmu_common.initial_unknowns import initial_dependencies

    classes = [slave_class(Path(fmu_dir) / f"{name}.fmu") for name in NAMES]
    plant, ctrl, own = loop(classes)
    _, _, core = loop(classes, checked=False)
    _, _, full = loop(classes, ctrl_values={"state_feedback": 1.0}, steps=100)
    # an FMU state taken, steps on, the state put back, the same steps again
    state = ctrl._get_fmu_state()
    before = ctrl._snapshot()
    ctrl.do_step(300 * DT, DT)
    moved = ctrl._snapshot() != before
    ctrl._set_fmu_state(state)
    restored = ctrl._snapshot() == before
    probe_before = {k: repr(v) for k, v in plant._snapshot().items()}
    initial_dependencies(plant, count=2)
    probe_kept = {k: repr(v) for k, v in plant._snapshot().items()} == probe_before
    print(json.dumps({
        "record": {name: list(slave._record) for name, slave in zip(NAMES, (plant, ctrl))},
        "in_dict": {name: sorted(set(slave._record) & set(vars(slave)))
                    for name, slave in zip(NAMES, (plant, ctrl))},
        "own": own, "core": core, "full": full, "state_moved": moved,
        "state_restored": restored, "probe_kept": probe_kept}))


if __name__ == "__main__":
    main(*sys.argv[1:])
