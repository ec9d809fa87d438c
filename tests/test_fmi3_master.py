"""The master (``orchestrator.master.fmi``, ``orchestrator.master.system``, the CLI) with FMI 3.0 FMUs.

The closed loop of every controller runs with FMI 3.0 FMUs and with mixed systems (an FMI 2.0
plant with an FMI 3.0 controller and the reverse), and gives the FMI 2.0 loop's recording to the
last bit. Two embedded-interpreter binaries (pythonfmu 0.7.0 and pythonfmu3) in one process:
several instances, instantiated and freed in turn, and a clean exit.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from conftest import ROOT, require_fmu, require_fmu3
from orchestrator import build
from orchestrator.master.fmi import CosimError, Fmu
from orchestrator.master.system import agc_system

CONTROLLERS = tuple(build.CONTROLLERS.values())
X_REF = 0.5e-3


def loop(plant, controller, **run):
    return agc_system(plant, controller).run(0.3, 1e-3, inputs={"controller.x_ref": X_REF},
                                             progress=False, **run)


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_fmi3_and_mixed_loops_match_the_fmi2_loop_bit_for_bit(fmu_dir, fmu3_dir, controller):
    v2 = {n: require_fmu(fmu_dir, n) for n in (build.PLANT, controller)}
    v3 = {n: require_fmu3(fmu3_dir, n) for n in (build.PLANT, controller)}
    reference = loop(v2[build.PLANT], v2[controller])
    # the loop does track: the set-point is a start value, approached along the prefilter
    # from where the piston is (bumpless start), so x follows x_d, not X_REF, after 0.3 s
    x, x_d = reference["plant.x"][-1], reference["controller.x_d"][-1]
    # (traditional backstepping has no integral action and lags: half way is tracking here)
    assert x_d > 0.2 * X_REF and 0.3 * x_d < x < 1.5 * x_d
    for plant, ctrl in ((v3, v3), (v2, v3), (v3, v2)):
        result = loop(plant[build.PLANT], ctrl[controller])
        assert result.names == reference.names
        assert np.array_equal(result.data, reference.data)


def test_jacobi_coupling_and_reset_in_fmi3(fmu_dir, fmu3_dir):
    """Jacobi coupling, and instances reset (fmi3Reset) and run again, as the sweep does."""
    name = "PidController"
    reference = loop(require_fmu(fmu_dir, build.PLANT), require_fmu(fmu_dir, name),
                     coupling="jacobi")
    paths = {"plant": require_fmu3(fmu3_dir, build.PLANT), "controller": require_fmu3(fmu3_dir, name)}
    instances = {k: Fmu(p, f"{k}_reset") for k, p in paths.items()}
    try:
        for _ in range(2):
            result = loop(paths["plant"], paths["controller"], coupling="jacobi",
                          instances=instances)
            assert np.array_equal(result.data, reference.data)
            for fmu in instances.values():
                fmu.reset()
    finally:
        for fmu in instances.values():
            fmu.close()


def test_fmi3_refusal_at_initialisation_stops_the_run_with_its_reason(fmu3_dir):
    paths = (require_fmu3(fmu3_dir, build.PLANT), require_fmu3(fmu3_dir, "PidController"))
    system = agc_system(*paths, controller_start={"v_max": -1.0})  # impossible: refused
    with pytest.raises(CosimError, match=r"controller: .*impossible parameter: v_max = -1.0"):
        system.run(0.01, 1e-3, progress=False)


def test_cli_runs_the_fmi3_fmus(fmu3_dir, tmp_path):
    out = tmp_path / "run.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", "run", "--scenario", "step-up",
         "--controller", "pid", "--fmus", str(fmu3_dir), "--stop-time", "0.2",
         "--output", str(out)], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    header = out.read_text().splitlines()[0].replace('"', "").split(",")
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data[-1, 0] == pytest.approx(0.2)
    assert 0.0 < data[-1, header.index("plant.x")] < 2 * X_REF  # the step-up is under way


MIXED_PROCESS = textwrap.dedent('''
    import sys
    from orchestrator.master.fmi import Fmu
    from orchestrator.master.system import agc_system
    fmi2, fmi3 = sys.argv[1], sys.argv[2]
    # several instances of both versions alive at once, then freed, then new ones
    for round_ in range(2):
        alive = [Fmu(f"{d}/{n}.fmu", f"{n}_{v}_{round_}_{k}") for k in range(2)
                 for v, d in (("2", fmi2), ("3", fmi3)) for n in ("AgcPlant", "PidController")]
        for fmu in alive:
            fmu.close()
    result = agc_system(f"{fmi2}/AgcPlant.fmu", f"{fmi3}/PidController.fmu").run(
        0.3, 1e-3, inputs={"controller.x_ref": 5e-4}, progress=False)
    print("X", repr(float(result["plant.x"][-1])))
''')


def test_mixed_versions_in_one_process_exit_cleanly(fmu_dir, fmu3_dir):
    paths = [require_fmu(fmu_dir, build.PLANT), require_fmu3(fmu3_dir, build.PLANT)]
    proc = subprocess.run([sys.executable, "-c", MIXED_PROCESS, str(paths[0].parent),
                           str(paths[1].parent)], capture_output=True, text=True, timeout=120,
                          cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert float(proc.stdout.split("X ")[1]) > 0.0
