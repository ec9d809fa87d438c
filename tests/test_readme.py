"""The README and the plant's page are part of the interface: the parameter table (docs/plant.md)
and the commands match the code."""
import re

import pytest
from pathlib import Path

from fmu_plant import physics

README = (Path(__file__).resolve().parent.parent / "README.md").read_text()
PLANT_DOC = (Path(__file__).resolve().parent.parent / "docs" / "plant.md").read_text()
CI = (Path(__file__).resolve().parent.parent / ".ci" / "run").read_text()


def table_rows():
    return {m.group(1): m.group(2)
            for m in re.finditer(r"^\| `(\w+)` \| [^|]+ \| ([^|]+) \|", PLANT_DOC, re.M)}


def test_every_plant_parameter_is_documented_with_its_default():
    rows = table_rows()
    for spec in physics.PARAMETERS:
        assert spec.name in rows, f"{spec.name} missing from docs/plant.md's parameter table"
        assert float(rows[spec.name]) == spec.start, spec.name


def test_ci_runs_the_readme_test_command():
    marker = README.index("<!-- test-command -->")
    block = README[marker:].split("```")[1]
    command = block.split("\n", 1)[1].strip()
    assert "pytest" in command and "pip install" in command
    assert "<!-- test-command -->" in CI  # .ci/run reads the line after that marker


def test_readme_plant_figures_measured(fmu_dir):
    """The plant alone, open loop, at 1 ms and 0.1 ms communication steps: how far apart x is
    (the README claims 2e-11 m), and xdot at 3 s of the README's fmpy example (1 V, 50 kN from
    t = 1 s; the README says 0.254 mm/s). Printed for the docs; asserted only to what the
    physics guarantees (the step barely matters: well below 1 um; xdot within 1 %)."""
    import numpy as np

    from conftest import require_fmu
    from orchestrator.master.system import System

    system = System()
    system.add_component("plant", require_fmu(fmu_dir, "AgcPlant"))
    cases = {"1 V from rest": [], "README example, 50 kN at 1 s": [(1.0, "plant.F_load", 5e4)]}
    for label, events in cases.items():
        runs = [system.run(3.0, h, inputs={"plant.v": 1.0, "plant.F_load": 0.0},
                           events=events, record=["plant.x", "plant.xdot"], progress=False)
                for h in (1e-3, 1e-4)]
        coarse, fine = runs[0], runs[1]
        x_fine = fine["plant.x"][::10]
        gap = float(np.max(np.abs(coarse["plant.x"] - x_fine)))
        print(f"README claim check, {label}: max |x(1 ms) - x(0.1 ms)| = {gap:.3g} m; "
              f"xdot(3 s) = {coarse['plant.xdot'][-1] * 1e3:.4g} mm/s")
        assert gap < 1e-6
        if events:
            assert coarse["plant.xdot"][-1] == pytest.approx(0.254e-3, rel=0.01)


def test_the_docs_host_commands_use_the_plants_value_references():
    """docs/non-python-hosts.md and docs/fmi3.md drive the plant by value reference in their C
    host commands: the numbers must be the FMU's (they move when variables are added)."""
    from fmu_plant.agc_plant_fmu import AgcPlant

    slave = AgcPlant(instance_name="docs")
    vr = {name: var.value_reference for name, (_, var) in slave._by_name.items()}
    docs = Path(__file__).resolve().parent.parent / "docs"
    for doc in ("non-python-hosts.md", "fmi3.md"):
        text = (docs / doc).read_text()
        said = re.search(r"v \(value reference (\d+)\) = 1 V, print x \((\d+)\)", text)
        assert said, f"{doc}: the host command's comment is not found"
        assert (int(said.group(1)), int(said.group(2))) == (vr["v"], vr["x"]), doc
        assert f"-s 0:{vr['v']}=1.0" in text, doc
