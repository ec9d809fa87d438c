"""docs/coils.md as a user follows it: the worked example's three files written out, the command
it gives run as written, and each error line it quotes produced by the mistake it names."""
import json
import re
import shlex
import subprocess
import sys

import pytest

from conftest import ROOT, require_fmu
from orchestrator.mill import stand as mill

DOC = (ROOT / "docs" / "coils.md").read_text()


def blocks():
    """``{file name: text}`` of the blocks marked ``<!-- file: NAME -->``."""
    return dict(re.findall(r"<!-- file: (\S+) -->\n```json\n(.*?)```", DOC, re.S))


def command():
    return re.search(r"<!-- command -->\n```bash\n(.*?)\n```", DOC, re.S).group(1)


@pytest.fixture
def example(tmp_path):
    for name, text in blocks().items():
        (tmp_path / name).write_text(text)
    return tmp_path


def agc(folder, *argv):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *argv], cwd=folder,
                          capture_output=True, text=True, timeout=600)


def test_the_example_holds_three_files_that_load(example):
    from orchestrator.mill import coil

    assert set(blocks()) == {"si-anode.json", "lab-calender.json", "my-coil.json"}
    c = coil.load(example / "my-coil.json")
    assert c.electrode_name == "si-anode" and c.mill_name == "lab-calender"
    assert c.stand_params()["M"] == 3.0e9 and c.cylinder == {"C_t": 1.1e-10}
    assert c.with_options(sensors="realistic").stand_sensor_values()["gauge_noise"] == 0.15e-6


def test_the_command_runs_as_written(example, fmu_dir):
    for name in mill.stand_fmus():
        require_fmu(fmu_dir, name)
    argv = shlex.split(command())
    assert argv[0] == "agc-cosim"
    done = agc(example, *argv[1:], "--fmus", str(fmu_dir))
    assert done.returncode == 0, done.stderr
    rows = [line for line in done.stdout.splitlines() if line.startswith("| ")]
    assert [r.split("|")[1].strip() for r in rows[1:]] == ["position", "gaugemeter", "monitor",
                                                           "force"]
    out = example / "results" / "my-coil"
    assert (out / "my-coil.png").is_file() and (out / "metrics.json").is_file()
    table = json.loads((out / "metrics.json").read_text())
    assert table["monitor"]["h_2sigma_um"] < table["position"]["h_2sigma_um"]


QUOTED = re.search(r"## What is checked.*?```\n(.*?)```", DOC, re.S).group(1).splitlines()
MISTAKES = [
    lambda c: {**c, "mill": {"base": "lab-calender.json", "M": -3e9}},
    lambda c: {**c, "sped": []},
    lambda c: {**c, "speed": [[0.0, 0.33], [3.0, 0.3], [2.0, 0.35]]},
    lambda c: {**c, "target": [[0.0, 50e-6]]},
]


@pytest.mark.parametrize("k", range(len(MISTAKES)))
def test_each_quoted_error_is_what_its_mistake_prints(example, k):
    data = MISTAKES[k](json.loads((example / "my-coil.json").read_text()))
    (example / "my-coil.json").write_text(json.dumps(data))
    done = agc(example, "run", "--scenario", "my-coil.json", "--mode", "monitor")
    assert done.returncode == 2
    quoted = QUOTED[k]
    printed = done.stderr.strip().splitlines()
    prefix = quoted.split("...")[0]
    assert any(line.startswith(prefix) and (line == quoted or quoted.endswith("..."))
               for line in printed), (quoted, printed)
