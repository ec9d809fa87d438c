"""The README is part of the interface: its parameter table and commands match the code."""
import re
from pathlib import Path

from fmu_plant import physics

README = (Path(__file__).resolve().parent.parent / "README.md").read_text()
CI = (Path(__file__).resolve().parent.parent / ".ci" / "run").read_text()


def table_rows():
    return {m.group(1): m.group(2) for m in re.finditer(r"^\| `(\w+)` \| [^|]+ \| ([^|]+) \|", README, re.M)}


def test_every_plant_parameter_is_documented_with_its_default():
    rows = table_rows()
    for spec in physics.PARAMETERS:
        assert spec.name in rows, f"{spec.name} missing from the README's parameter table"
        assert float(rows[spec.name]) == spec.start, spec.name


def test_ci_runs_the_readme_test_command():
    marker = README.index("<!-- test-command -->")
    block = README[marker:].split("```")[1]
    command = block.split("\n", 1)[1].strip()
    assert "pytest" in command and "pip install" in command
    assert "<!-- test-command -->" in CI  # .ci/run reads the line after that marker
