"""What building the FMUs costs: ``agc-cosim build`` alone, and the README's first command.

Two parts, both printing wall and CPU time (user + system of the child processes, which other
jobs on a shared machine disturb less than the wall clock):

- this checkout's ``agc-cosim build`` (FMI 2.0) and ``agc-cosim build --fmi both``, each in a
  fresh process into an empty temporary folder (nothing compiled before: the compiled core is
  cached for the life of one process only), ``--repeats`` times interleaved, medians; with the
  number of modules the build compiled and of compiled modules its FMUs bundle, from the FMUs'
  ``model_core.json``;
- with ``--first-command REV [REV ...]``: for each revision, a fresh ``git clone`` of this
  repository at that revision, in which the README's first command (its first ``bash`` block
  that runs ``agc-cosim build``) runs part by part (venv, pip install, build, compare), then
  ``agc-cosim build`` again into an empty folder, FMI 2.0 and ``--fmi both``. The revisions take
  turns for ``--rounds`` rounds; medians per revision, and the ratio of each to the first.

Run: ``.venv/bin/python benchmarks/bench_build.py [--repeats 3]
[--first-command BASE HEAD] [--rounds 1]`` (about 1 min per repeat; the first command about
4 min per revision and round).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shlex
import statistics
import subprocess
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def timed(command: list[str], cwd: Path, env=None) -> tuple[float, float]:
    """(wall s, CPU s of the children) of running ``command`` to its end; fails loudly."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    run = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if run.returncode != 0:
        raise SystemExit(f"{shlex.join(command)} failed ({run.returncode}):\n"
                         f"{run.stderr[-3000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def core_counts(folder: Path) -> tuple[int, int]:
    """(distinct compiled modules, compiled modules bundled) over the FMUs under ``folder``."""
    distinct, bundled = set(), 0
    for fmu in sorted(folder.rglob("*.fmu")):
        with zipfile.ZipFile(fmu) as archive:
            record = json.loads(archive.read("resources/model_core.json"))
        distinct |= set(record["compiled"])
        bundled += len(record["compiled"])
    return len(distinct), bundled


def builds(checkout: Path, repeats: int) -> dict:
    """``agc-cosim build`` (FMI 2.0) and ``--fmi both`` of ``checkout``'s venv, interleaved;
    ``{case: [(wall, cpu), ...]}`` and the module counts of the last build of each case."""
    agc = str(checkout / ".venv" / "bin" / "agc-cosim")
    cases = {"build": [], "build --fmi both": []}
    counts = {}
    for _ in range(repeats):
        for case, extra in (("build", []), ("build --fmi both", ["--fmi", "both"])):
            with tempfile.TemporaryDirectory(prefix="agc-bench-build-") as out:
                cases[case].append(timed([agc, "build", "--out", out, *extra], checkout))
                counts[case] = core_counts(Path(out))
    return {"times": cases, "counts": counts}


def first_command(readme: Path) -> list[str]:
    """The parts (joined by ``&&``) of the README's first bash command that runs the build."""
    blocks = re.findall(r"```bash\n(.*?)```", readme.read_text(encoding="utf-8"), re.S)
    for block in blocks:
        for line in block.splitlines():
            if "agc-cosim build" in line:
                return [part.strip() for part in line.split("&&")]
    raise SystemExit(f"{readme}: no bash command runs agc-cosim build")


def clone_run(revision: str) -> dict:
    """The README's first command, part by part, in a fresh clone at ``revision``; then the
    build alone (FMI 2.0, both) into empty folders. ``{label: (wall, cpu)}``."""
    with tempfile.TemporaryDirectory(prefix="agc-bench-clone-") as tmp:
        checkout = Path(tmp) / "agc-cosim"
        subprocess.run(["git", "clone", "-q", "--no-checkout", str(ROOT), str(checkout)],
                       check=True)
        subprocess.run(["git", "-C", str(checkout), "checkout", "-q", sha(revision)],
                       check=True)
        env = {k: v for k, v in os.environ.items() if k != "VIRTUAL_ENV"}
        result = {}
        for part in first_command(checkout / "README.md"):
            label = ("venv" if " venv " in part else "pip install" if "pip install" in part
                     else part.split("agc-cosim", 1)[-1].split()[0] if "agc-cosim" in part
                     else part)
            result[label] = timed(["bash", "-c", part], checkout, env)
        result["first command"] = tuple(map(sum, zip(*result.values())))
        alone = builds(checkout, 1)["times"]
        result.update({f"{case} alone": times[0] for case, times in alone.items()})
        return result


def sha(revision: str) -> str:
    """The commit of ``revision`` in this repository."""
    return subprocess.run(["git", "-C", str(ROOT), "rev-parse", revision], capture_output=True,
                          text=True, check=True).stdout.strip()


def row(label: str, samples: list[tuple[float, float]], first=None) -> str:
    wall = statistics.median(s[0] for s in samples)
    cpu = statistics.median(s[1] for s in samples)
    ratio = ""
    if first:
        ratio = (f"  {wall / statistics.median(s[0] for s in first):5.2f}"
                 f"  {cpu / statistics.median(s[1] for s in first):5.2f}")
    return f"  {label:28s} {wall:7.1f} {cpu:7.1f}{ratio}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--first-command", nargs="+", metavar="REV", default=None)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--no-build", action="store_true", help="skip this checkout's builds")
    args = parser.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f}; {os.cpu_count()} cores")
    if not args.no_build:
        measured = builds(ROOT, args.repeats)
        print(f"\nthis checkout, {args.repeats} repeats, medians:   wall s   CPU s")
        for case, samples in measured["times"].items():
            distinct, bundled = measured["counts"][case]
            print(row(f"agc-cosim {case}", samples)
                  + f"   ({distinct} modules compiled, {bundled} bundled)")
    if args.first_command:
        runs = {rev: [] for rev in args.first_command}
        for _ in range(args.rounds):
            for rev in args.first_command:
                runs[rev].append(clone_run(rev))
        first = runs[args.first_command[0]]
        print(f"\nfresh clones, {args.rounds} round(s), medians; ratio to "
              f"{args.first_command[0]}:")
        for rev, results in runs.items():
            print(f"{rev} ({sha(rev)[:7]}):{'':17s}wall s   CPU s  wall x  CPU x")
            for label in results[0]:
                print(row(label, [r[label] for r in results],
                          None if rev == args.first_command[0]
                          else [r[label] for r in first]))
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
