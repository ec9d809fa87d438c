"""The compiled model core against the pure-Python one: the ratios, in one run.

Self-contained: builds the plant and the adaptive controller twice into a temporary folder,
with the compiled core (``orchestrator.build.compile_core``) and with ``--pure-python``, from the
sources as they are, so it measures whatever the models are when it is run. Each core is timed
in child processes of its own (``--child``; the master gives each FMU its own bundled modules,
``orchestrator.master.isolation``, and the child checks which files they are), interleaved,
``--repeats`` times (medians, CPU time of the thread, which no other thread of the process
disturbs):

(a)  the 3 s step-up loop (1 ms) through the project's fmpy master on these FMUs, on the
     master's compiled stepping loop when it is built (``orchestrator.master.stepping``), and (a_py)
     on its Python loop;
(b)  the same loop without FMI (``orchestrator.experiment.direct``) on the pure-Python modules of the
     source tree, imported apart from the FMUs' copies;
(b') the same loop without FMI on the modules the FMUs run, recording every sample as the
     direct loop does (its Python loop and recording cost nearly what the model does);
(m)  the model's own cost: the calls the two FMUs' steps make (the law's sample, the plant's
     step and sensors), on the FMUs' own modules, parameter objects and records of variables
     (as the slaves are), in a bare loop (``loops.model_loop``; its final position is checked
     against the FMU loop's);
(g)  the two FMUs' slave classes (their own scripts and modules) called in Python as the
     master calls the FMUs, no binary (``loops.slave_loops``), and (g_step) the same calling
     ``step`` instead of ``do_step``: g - g_step is what do_step's guards, snapshot and check
     cost, g_step - m the get/set calls and the slaves' step methods, a - g the binaries;
(e)  the master on two empty pythonfmu FMUs (one input, one output, nothing in doStep): the
     floor of any pythonfmu loop; (e_py) the same on the master's Python loop;
(c)  the same FMUs in libcosim (wall time: its worker threads), in a child of its own: after
     its first execution libcosim leaves a thread that keeps one core busy for the life of the
     process, which would slow down and inflate everything timed after it in that process;
     and (c_e), interleaved with it, two empty pythonfmu FMUs in a loop in libcosim: what
     libcosim costs with pythonfmu FMUs that do nothing (its step, its worker threads taking
     turns at the one interpreter lock of the process);
(limit) the same closed loop written for speed alone in C (``limit_loop.c``, built here with
     the flags of the compiled core; ``limit.py``), on the parameters of the FMUs' own modules,
     held to the product's trajectory (it prints the largest difference and whether the bits
     are equal): what the model costs in machine code.

With ``--baseline REV`` a third build, "today": the FMUs of revision ``REV`` (``git archive``
into a temporary folder, built there by that revision's own builder with its compiled core),
timed in the same children and sweeps, so that "how much faster than REV" comes from one run.

The children of the cores alternate for ``--rounds`` rounds. The sweep's samples per second
on one Dask worker (``agc-cosim sweep``'s loop) are measured for every core after that; the
baseline's with its own sweep code too (its engine, its master), in a child in its tree.

Ratios: m_compiled / limit (the model against machine code; b' / limit too), a_compiled / e (the FMU loop
against two empty pythonfmu FMUs), the sweep's rate and libcosim's speed against ``REV``'s;
a_compiled / b (the FMU loop against the plain-Python loop) and (a_compiled - b'_compiled) / e
(the FMI layer's overhead against the empty pythonfmu loop).

Run: ``.venv/bin/python benchmarks/bench_core.py [--repeats 5] [--rounds 2] [--samples 16]
[--no-sweep] [--baseline REV]`` (about 3 minutes, 5 with a baseline).
"""
from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import io
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from xml.etree import ElementTree as ET

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "benchmarks")]

from orchestrator.build.compile_core import SLAVE_MODULES  # noqa: E402 - imports no model package

T = 3.0  # simulated seconds of one loop
MODEL_PACKAGES = ("fmu_plant", "fmu_controller")
#: imported from the source tree for (b): the models and the FMI layer's float helpers
SOURCE_PACKAGES = MODEL_PACKAGES + ("fmu_common",)


# ---- in the child: one core ---------------------------------------------------------------------
@contextlib.contextmanager
def source_tree_modules():
    """Import model modules from the source tree (``.py``) apart from the FMUs' copies: the
    FMUs keep the module objects they bound at import; ``sys.modules`` is restored after."""
    names = [n for n in sys.modules if n.split(".")[0] in SOURCE_PACKAGES
             or n == "orchestrator.experiment.direct"]
    saved_modules = {n: sys.modules.pop(n) for n in names}
    saved_path = list(sys.path)
    sys.path[:] = [str(ROOT)] + [p for p in sys.path if "resources" not in p]
    importlib.invalidate_caches()
    try:
        yield
    finally:
        for name in [n for n in sys.modules if n.split(".")[0] in SOURCE_PACKAGES
                     or n == "orchestrator.experiment.direct"]:
            del sys.modules[name]
        sys.modules.update(saved_modules)
        sys.path[:] = saved_path


def child(fmu_dir: Path, repeats: int, limit_library: Path | None = None,
          direct_source: Path | None = None) -> dict:
    """Time (a), (b), (b'), (e) and the machine-code loop (with ``limit_library``) interleaved
    on the FMUs in ``fmu_dir`` (CPU time of this thread); medians. (b') runs the direct loop of
    ``direct_source`` (an ``orchestrator/experiment/direct.py``: a baseline's own, written for
    its model modules), by default this tree's."""
    import bench_layers
    from loops import X_REF, FmpyLoop, direct_run
    from orchestrator.master import stepping
    from orchestrator.master.system import System

    # before any FMU is loaded: after, "import pythonfmu" finds an FMU's copy, without binaries
    empty_path = bench_layers.build_empty(Path(tempfile.mkdtemp(prefix="agc-bench-core-")))
    from orchestrator.master import isolation

    loop = FmpyLoop(fmu_dir)    # loads the FMUs, each on its own modules (orchestrator.master.isolation)
    folders = {name: fmu._unzipdir for name, fmu in loop.fmus.items()}
    own = {**isolation.modules_of(folders["plant"]), **isolation.modules_of(folders["controller"])}
    loaded = {n: m.__file__ for n, m in own.items()  # the modules, not the packages
              if n.split(".")[0] in MODEL_PACKAGES and "." in n and getattr(m, "__file__", None)}
    sys.modules.pop("orchestrator.experiment.direct", None)
    with isolation.own_modules(folders["plant"]):   # bound to the plant FMU's modules
        if direct_source is None:
            core_direct = importlib.import_module("orchestrator.experiment.direct")
        else:
            spec = importlib.util.spec_from_file_location("orchestrator.experiment.direct",
                                                          direct_source)
            core_direct = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(core_direct)
    core_law = isolation.modules_of(folders["controller"])["fmu_controller.adaptive"]
    with source_tree_modules():
        pure_direct = importlib.import_module("orchestrator.experiment.direct")
        pure_law = importlib.import_module("fmu_controller.adaptive")
        pure_floats = sys.modules["fmu_common.floats"].__file__
    assert pure_direct.physics.__file__.endswith(".py") and pure_law.__file__.endswith(".py")
    assert pure_floats.endswith(".py"), pure_floats

    empty = System()
    for name in ("e1", "e2"):
        empty.add_component(name, empty_path["BenchEmptyRaw"])
    empty.connect("e1.y", "e2.u")
    empty.connect("e2.y", "e1.u")

    def on_python_loop(run):
        """``run`` with the master on its Python loop (orchestrator.master.stepping)."""
        def wrapped():
            before = os.environ.get(stepping.CHOICE_VARIABLE)
            os.environ[stepping.CHOICE_VARIABLE] = "python"
            try:
                return run()
            finally:
                if before is None:
                    del os.environ[stepping.CHOICE_VARIABLE]
                else:
                    os.environ[stepping.CHOICE_VARIABLE] = before
        return wrapped

    run_a = lambda: (loop.run(), loop.reset())  # noqa: E731
    run_e = lambda: empty.run(T, 1e-3, progress=False)  # noqa: E731
    cases = {"a": run_a, "b": lambda: direct_run(pure_direct, pure_law),
             "b_core": lambda: direct_run(core_direct, core_law), "e": run_e,
             "a_py": on_python_loop(run_a), "e_py": on_python_loop(run_e)}
    from loops import model_loop, slave_loops

    core_modules = {**isolation.modules_of(folders["plant"]),
                    **isolation.modules_of(folders["controller"])}
    model = model_loop(core_modules["fmu_plant.physics"], core_modules["fmu_plant.sensors"],
                       core_law)
    cases["m"] = model
    slaves = slave_loops(*(_slave_class(folders[name]) for name in ("plant", "controller")),
                         *(Path(folders[name]) / "resources" for name in ("plant", "controller")))
    cases["g"], cases["g_step"] = slaves["fmi"], slaves["step"]
    if limit_library is not None:
        import limit

        core_physics = isolation.modules_of(folders["plant"])["fmu_plant.physics"]
        machine = limit.LimitLoop(limit_library, core_physics, core_law, X_REF)
        cases["limit"] = machine.run
    for run in cases.values():  # warm-up: imports, first calls
        run()
    times = {k: [] for k in cases}
    for _ in range(repeats):
        for name, run in cases.items():
            start = time.thread_time()
            run()
            times[name].append(time.thread_time() - start)
    loop.run()
    product = direct_run(core_direct, core_law)
    final = loop.result["plant.x"][-1]
    same = bool((loop.result["plant.x"] == product["x"]).all() and model() == final
                and slaves["fmi"]() == final == slaves["step"]())  # a numpy bool is no JSON
    limit_diff = machine.compare(product) if limit_library is not None else None
    return {"median": {k: statistics.median(v) for k, v in times.items()},
            "loaded": loaded, "a_equals_b_core": same, "master_loop": stepping.describe(),
            "a_loop": loop.result.meta["master_loop"], "limit_diff": limit_diff}


def _slave_class(unzipdir):
    """The slave class of the FMU unpacked in ``unzipdir``, from its own script and modules."""
    from orchestrator.master import isolation

    resources = Path(unzipdir) / "resources"
    script = (resources / "slavemodule.txt").read_text().strip()
    with isolation.own_modules(unzipdir):
        module = importlib.import_module(script)
    name = ET.parse(Path(unzipdir) / "modelDescription.xml").getroot().get("modelName")
    return getattr(module, name)


def cosim_child(fmu_dir: Path, repeats: int) -> dict:
    """Time (c), libcosim on the FMUs in ``fmu_dir``, and (c_e), libcosim on two empty
    pythonfmu FMUs wired in a loop (wall time), interleaved; the medians."""
    import bench_layers
    from fmpy import read_model_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave
    from loops import CosimLoop

    scratch = tempfile.TemporaryDirectory(prefix="agc-bench-core-")  # gone with the child
    empty = str(bench_layers.build_empty(Path(scratch.name))["BenchEmptyRaw"])
    vr = {v.name: v.valueReference for v in read_model_description(empty).modelVariables}

    class EmptyLoop:
        def load(self):
            self.execution = CosimExecution.from_step_size(step_size=1_000_000)  # ns
            e1, e2 = (self.execution.add_local_slave(CosimLocalSlave(empty, name))
                      for name in ("e1", "e2"))
            self.execution.connect_real_variables(e1, vr["y"], e2, vr["u"])
            self.execution.connect_real_variables(e2, vr["y"], e1, vr["u"])

        def run(self):
            if not self.execution.step(round(T / 1e-3)):
                raise RuntimeError("libcosim step failed")

    loops = {"c": CosimLoop(fmu_dir), "c_e": EmptyLoop()}
    for cosim in loops.values():  # warm-up
        cosim.load()
        cosim.run()
    times = {name: [] for name in loops}
    for _ in range(repeats):
        for name, cosim in loops.items():
            cosim.load()
            start = time.perf_counter()
            cosim.run()
            times[name].append(time.perf_counter() - start)
    return {"median": {name: statistics.median(t) for name, t in times.items()}}


# ---- in the parent ----------------------------------------------------------------------------
def build(out: Path) -> dict:
    """``{core: folder}`` with the plant and the adaptive controller of each core."""
    from orchestrator import build as builder
    from orchestrator.build.compile_core import Core

    names = [builder.PLANT, builder.CONTROLLERS["adaptive"]]
    folders = {}
    for core, pure in (("compiled", False), ("pure", True)):
        with Core(pure_python=pure) as c:
            if c.reason and not pure:
                raise SystemExit(f"bench_core: no compiled core here ({c.reason})")
            folders[core] = out / core
            builder.build_all(folders[core], names=names, core=c)
            print(f"{core:8s}: " + "; ".join(f"{n} {c.summary(n)}" for n in names)
                  + "".join(f"\n  warning: {w}" for n in names for w in c.warnings(n)))
    return folders


#: run in the baseline's tree by its own interpreter: its builder, its compiled core
BASELINE_BUILD = """
import sys
from orchestrator import build as builder
from orchestrator.build.compile_core import Core
names = [builder.PLANT, builder.CONTROLLERS["adaptive"]]
with Core() as c:
    if c.reason:
        raise SystemExit(f"no compiled core ({c.reason})")
    builder.build_all(sys.argv[1], names=names, core=c)
    print("; ".join(f"{n} {c.summary(n)}" for n in names))
"""


def build_baseline(rev: str, out: Path) -> Path:
    """The plant and the adaptive controller of revision ``rev`` (the whole tree by ``git
    archive``, built by its own builder in a child) in ``out / "today"``."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True,
                             check=True).stdout
    tree = out / f"tree-{rev}"
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(tree)
    folder = out / "today"
    run = subprocess.run([sys.executable, "-c", BASELINE_BUILD, str(folder)], cwd=str(tree),
                         capture_output=True, text=True, timeout=1800)
    if run.returncode:
        raise SystemExit(f"bench_core: the build of {rev} failed:\n{run.stderr[-3000:]}")
    print(f"today   : {rev}: {run.stdout.strip()}")
    # its master's compiled stepping loop, as `pip install` builds it (git archive has only the
    # .pyx), for its own sweep (BASELINE_SWEEP)
    if (tree / "setup.py").is_file():
        stepper = subprocess.run([sys.executable, "setup.py", "-q", "build_ext", "--inplace"],
                                 cwd=str(tree), capture_output=True, text=True, timeout=900)
        if stepper.returncode:
            raise SystemExit(f"bench_core: the stepping loop of {rev} was not built:\n"
                             f"{stepper.stderr[-3000:]}")
    return folder


def run_child(folder: Path, repeats: int, part: str = "--child", limit_library=None,
              direct_source=None) -> dict:
    extra = ["--limit-library", str(limit_library)] if limit_library else []
    extra += ["--direct-source", str(direct_source)] if direct_source else []
    proc = subprocess.run([sys.executable, __file__, part, str(folder), "--repeats",
                           str(repeats)] + extra, capture_output=True, text=True, timeout=1200)
    if proc.returncode:
        raise SystemExit(f"bench_core child failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


#: run in the baseline's tree by this interpreter: that revision's sweep (its master, its
#: engine, its loop task) on that revision's FMUs, as a user of that revision ran it
BASELINE_SWEEP = """
import json, sys
from pathlib import Path
tree, folder, samples, repeats = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
sys.path[:0] = [str(tree), str(tree / "benchmarks")]
from loops import sweep_rate
from orchestrator.studies import sampling, sweep
job, blobs = sweep.make_job("step-up", "adaptive", folder)
ranges = sampling.default_ranges(sampling.nominal_values(*(folder / n for n in job.fmu_names)))
draws = sampling.draw(ranges, samples, "lhs", seed=0)
from orchestrator.master import stepping
print(json.dumps(dict(sweep_rate(1, job, blobs, draws, repeats), master_loop=stepping.describe())))
"""


def sweep_rates(folders: dict, samples: int, repeats: int, rounds: int,
                baseline_tree: Path | None = None) -> dict:
    """``{core: {"rate": samples/s, "sample_s": s, "physics": [files]}}``: one Dask worker, the
    clusters of the cores alternating for ``rounds`` rounds; medians over the rounds. The
    baseline ("today", in ``baseline_tree``) runs its own sweep code in a child process, so that
    its rate is the whole of what that revision did, engine and FMUs."""
    from loops import sweep_rate
    from orchestrator.master import stepping
    from orchestrator.studies import sampling, sweep

    jobs = {}
    for core, folder in folders.items():
        if core == "today":
            continue
        job, blobs = sweep.make_job("step-up", "adaptive", folder)
        ranges = sampling.default_ranges(sampling.nominal_values(
            *(folder / n for n in job.fmu_names)))
        jobs[core] = job, blobs, sampling.draw(ranges, samples, "lhs", seed=0)
    runs = {core: [] for core in folders}
    for _ in range(rounds):
        for core in folders:
            if core == "today":
                proc = subprocess.run([sys.executable, "-c", BASELINE_SWEEP, str(baseline_tree),
                                       str(folders[core]), str(samples), str(repeats)],
                                      cwd=str(baseline_tree), capture_output=True, text=True,
                                      timeout=1800)
                if proc.returncode:
                    raise SystemExit(f"bench_core: the baseline's sweep failed:\n"
                                     f"{proc.stderr[-3000:]}")
                runs[core].append(json.loads(proc.stdout.strip().splitlines()[-1]))
                continue
            job, blobs, draws = jobs[core]
            runs[core].append(dict(sweep_rate(1, job, blobs, draws, repeats),
                                   master_loop=stepping.describe()))
    return {core: {"rate": statistics.median(r["rate"] for r in rs),
                   "sample_s": statistics.median(r["sample_s"] for r in rs),
                   "physics": sorted({p for r in rs for p in r["physics"] if p}),
                   "master_loop": rs[0]["master_loop"]}
            for core, rs in runs.items()}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per child")
    parser.add_argument("--rounds", type=int, default=2, help="children per core, alternating")
    parser.add_argument("--samples", type=int, default=16, help="sweep samples per repeat")
    parser.add_argument("--no-sweep", action="store_true")
    parser.add_argument("--baseline", default=None, metavar="REV",
                        help="also build and time the FMUs of this revision (\"today\")")
    parser.add_argument("--child", type=Path, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--cosim-child", type=Path, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--limit-library", type=Path, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--direct-source", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.repeats, args.limit_library,
                               args.direct_source)))
        return
    if args.cosim_child:
        print(json.dumps(cosim_child(args.cosim_child, args.repeats)))
        return
    import limit

    load = os.getloadavg()[0]
    out = Path(tempfile.mkdtemp(prefix="agc-bench-core-"))
    folders = build(out)
    if args.baseline:
        folders["today"] = build_baseline(args.baseline, out)
    library = limit.build(out)
    runs = {core: [] for core in folders}
    for _ in range(args.rounds):
        for core, folder in folders.items():
            direct = (out / f"tree-{args.baseline}" / "orchestrator" / "experiment" / "direct.py"
                      if core == "today" else None)  # the baseline's loop on its modules
            result = run_child(folder, args.repeats, limit_library=library,
                               direct_source=direct)
            result["median"].update(run_child(folder, args.repeats, "--cosim-child")["median"])
            runs[core].append(result)
    for core, results in runs.items():
        # the slave modules stay source in every core (orchestrator.build.compile_core.SLAVE_MODULES)
        kinds = {p.endswith(".py") for r in results for p in r["loaded"].values()
                 if os.path.basename(p).split(".")[0] + ".py" not in SLAVE_MODULES}
        expected = {core == "pure"}
        if kinds != expected:
            raise SystemExit(f"bench_core: the {core} FMUs did not run the {core} core: "
                             f"{results[0]['loaded']}")
    m = {core: {k: statistics.median(r["median"][k] for r in results)
                for k in results[0]["median"]} for core, results in runs.items()}

    def within(core, f):
        """``f(medians of one child)``: ratios within each child (same process, interleaved),
        then the median over the children."""
        return statistics.median(f(r["median"]) for r in runs[core])

    ratio = {core: {
        "a/b": within(core, lambda r: r["a"] / r["b"]),
        "a/e": within(core, lambda r: r["a"] / r["e"]),
        "b_core/limit": within(core, lambda r: r["b_core"] / r["limit"]),
        "m/limit": within(core, lambda r: r["m"] / r["limit"]),
        "overhead/e": within(core, lambda r: (r["a"] - r["b_core"]) / r["e"]),
        "a_py/b": within(core, lambda r: r["a_py"] / r["b"]),
        "overhead_py/e_py": within(core, lambda r: (r["a_py"] - r["b_core"]) / r["e_py"]),
        "c/b": within(core, lambda r: r["c"] / r["b"])} for core in runs}

    ms = lambda s: 1e3 * s / T  # noqa: E731 - ms per simulated second
    cores = list(folders)
    print(f"\n3 s step-up loop at 1 ms, plant + adaptive controller; medians of {args.repeats} "
          f"interleaved runs in each of {args.rounds} child processes per core; "
          f"{os.cpu_count()} cores, load average {load:.1f} at the start, "
          f"{os.getloadavg()[0]:.1f} at the end of the loops")
    print(f"master loop: {runs['compiled'][0]['master_loop']}; (a) and (e) ran on "
          f"{runs['compiled'][0]['a_loop']}, (a_py) and (e_py) on its Python loop")
    header = {"compiled": "compiled", "pure": "pure", "today": f"{args.baseline}"[:9]}
    print(f"{'ms per simulated s (CPU)':44s}" + "".join(f" {header[c]:>9s}" for c in cores)
          + f" {'limit':>9s}")
    # the limit column: the model in machine code, on pythonfmu's floor where there is FMI
    lim = m["compiled"]["limit"]
    limits = {"a": m["compiled"]["e"] + lim, "a_py": m["compiled"]["e_py"] + lim, "b": lim,
              "b_core": lim, "m": lim, "e": m["compiled"]["e"], "e_py": m["compiled"]["e_py"]}
    for key, label in (("a", "(a) fmpy master on the FMUs"),
                       ("a_py", "(a_py) the same, the master's Python loop"),
                       ("b", "(b) direct, pure Python, no FMI"),
                       ("b_core", "(b') direct on the FMUs' own modules"),
                       ("m", "(m) the model's calls alone, FMUs' modules"),
                       ("g", "(g) the slaves called in Python, do_step"),
                       ("g_step", "(g_step) the same, step instead of do_step"),
                       ("e", "(e) master on two empty pythonfmu FMUs"),
                       ("e_py", "(e_py) the same, the master's Python loop"),
                       ("c", "(c) libcosim on the FMUs (wall)"),
                       ("c_e", "(c_e) libcosim on two empty pythonfmu FMUs")):
        print(f"{label:44s}" + "".join(f" {ms(m[c][key]):9.1f}" for c in cores)
              + (f" {ms(limits[key]):9.2f}" if key in limits else f" {'-':>9s}"))
    diffs = [r["limit_diff"] for rs in runs.values() for r in rs]
    print(f"limit: the same loop in machine code (benchmarks/limit_loop.c), "
          f"{ms(lim):.2f} ms per simulated s; largest difference from the product's trajectory "
          f"{max(d[0] for d in diffs):.1e} of each column's range, equal to the last bit: "
          f"{all(d[1] for d in diffs)}; e + limit in the rows of (a): the model in machine "
          "code on the floor of two pythonfmu FMUs")
    us = lambda s: 1e6 * s / round(T / 1e-3)  # noqa: E731 - us per step
    for core in cores:
        r = m[core]
        print(f"{header[core]}: the FMI layer's Python part per step (both FMUs) g - m = "
              f"{us(r['g'] - r['m']):.2f} us: the guards, snapshot and check of do_step g - "
              f"g_step = {us(r['g'] - r['g_step']):.2f} us, get/set and the slaves' step "
              f"methods g_step - m = {us(r['g_step'] - r['m']):.2f} us; the binaries and the "
              f"master a - g = {us(r['a'] - r['g']):.2f} us, e = {us(m['compiled']['e']):.2f} us")
    rc, rp = ratio["compiled"], ratio["pure"]
    verdict = lambda ok: "met" if ok else "NOT met"  # noqa: E731
    print(f"\nm_compiled / limit = {rc['m/limit']:.2f}   (target <= 2: "
          f"{verdict(rc['m/limit'] <= 2.0)}; pure core: {rp['m/limit']:.2f}"
          + (f", {args.baseline}: {ratio['today']['m/limit']:.2f}" if "today" in runs
             else "") + f"); b'_compiled / limit = {rc['b_core/limit']:.2f} (the direct loop's "
          "recording included)")
    print(f"a_compiled / e = {rc['a/e']:.2f}   (target <= 1.3: {verdict(rc['a/e'] <= 1.3)}; "
          f"pure core: {rp['a/e']:.2f}"
          + (f", {args.baseline}: {ratio['today']['a/e']:.2f}" if "today" in runs else "") + ")")
    if "today" in runs:
        speed = m["today"]["c"] / m["compiled"]["c"]
        floor = m["compiled"]["c_e"]
        print(f"libcosim {args.baseline} / compiled = {speed:.2f}   (target >= 1.5: "
              f"{verdict(speed >= 1.5)}); libcosim's own floor, two empty pythonfmu FMUs: "
              f"c_e = {ms(floor):.1f} ms per simulated s, so c_{args.baseline} / c_e = "
              f"{m['today']['c'] / floor:.2f} and c_compiled / c_e = "
              f"{m['compiled']['c'] / floor:.2f} (1.5 times faster than {args.baseline} is "
              f"{ms(m['today']['c'] / 1.5):.1f}, {m['today']['c'] / 1.5 / floor:.2f} c_e)")
        print(f"the FMU loop a_{args.baseline} / a_compiled = "
              f"{m['today']['a'] / m['compiled']['a']:.2f}, b'_{args.baseline} / b'_compiled = "
              f"{m['today']['b_core'] / m['compiled']['b_core']:.2f}")
    print(f"a_compiled / b = {rc['a/b']:.2f}   (pure core: a/b = {rp['a/b']:.2f})")
    print(f"(a - b') / e, compiled = {rc['overhead/e']:.2f}   (pure core: {rp['overhead/e']:.2f})")
    print(f"with the master's Python loop: a_py / b = {rc['a_py/b']:.2f}, (a_py - b') / e_py = "
          f"{rc['overhead_py/e_py']:.2f} (pure core: {rp['a_py/b']:.2f}, "
          f"{rp['overhead_py/e_py']:.2f})")
    print(f"floor: the empty pythonfmu loop costs e/b = "
          f"{within('compiled', lambda r: r['e'] / r['b']):.2f} of the plain-Python loop")
    print(f"model's own cost b'/b: compiled {m['compiled']['b_core'] / m['compiled']['b']:.2f}; "
          f"FMU loop a_pure / a_compiled = {m['pure']['a'] / m['compiled']['a']:.2f}; "
          f"libcosim c_pure / c_compiled = {m['pure']['c'] / m['compiled']['c']:.2f} "
          f"(c/b: compiled {rc['c/b']:.2f}, pure {rp['c/b']:.2f})")
    print("compiled loop equals the direct loop on its modules (and (m) its final position) "
          "to the last bit: "
          f"{all(r['a_equals_b_core'] for r in runs['compiled'])}")
    if not args.no_sweep:
        rates = sweep_rates(folders, args.samples, 3, args.rounds,
                            out / f"tree-{args.baseline}" if args.baseline else None)
        print(f"\nsweep, 1 Dask worker, {args.samples} samples of 3 s (model-error draws), "
              f"median of 3 in each of {args.rounds} clusters per core, alternating"
              + (f"; {args.baseline} on its own sweep code" if args.baseline else "") + ":")
        for core, r in rates.items():
            print(f"  {header[core]:9s} {r['rate']:6.2f} samples/s ({r['sample_s']:.3f} s a "
                  f"sample in its worker; fmu_plant.physics from "
                  f"{[Path(f).name for f in r['physics']]}; master loop: "
                  f"{r['master_loop'].split(' (')[0]})")
        c, p = rates["compiled"], rates["pure"]
        print(f"compiled / pure = {c['rate'] / p['rate']:.2f}"
              + (f"; compiled / {args.baseline} = {c['rate'] / rates['today']['rate']:.2f}   "
                 f"(target >= 1.8: {verdict(c['rate'] / rates['today']['rate'] >= 1.8)})"
                 if "today" in rates else ""))
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
