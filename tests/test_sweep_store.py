"""A campaign's folder (orchestrator/studies/sweep_store.py): manifest, journal, table. No Dask,
no FMUs: rows are made here, and a writer process is killed with SIGKILL mid-append."""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from orchestrator.master.fmi import CosimError
from orchestrator.studies import sweep_store
from orchestrator.studies.sweep_store import JOURNAL, MANIFEST, PARQUET, Store

pq = pytest.importorskip("pyarrow.parquet")
PARAMETERS = ["plant.F_c"]
N = 6
DRAWS = np.array([[2000.0 + 0.1 * i + 1 / 3] for i in range(N)])
COLUMNS = {"sample": "int", "plant.F_c": "float", "status": "str", "reason": "str",
           "settle_time_s": "float", "limit_cycle": "bool", "worker": "str", "wall_s": "float"}


def manifest(**changes):
    m = {"kind": "loop", "scenario": {"name": "step-up", "digest": "abc"},
         "fmus": {"AgcPlant.fmu": "f00"}, "fixed": {"plant": {}},
         "sampling": {"method": "lhs", "seed": 3, "samples": N,
                      "ranges": ["plant.F_c=2000.0:2001.0"]},
         "columns": COLUMNS}
    for path, value in changes.items():
        *parents, last = path.split("__")
        target = m
        for key in parents:
            target[key] = dict(target[key])
            target = target[key]
        target[last] = value
    return m


def row(i, **extra):
    return {"sample": i, "plant.F_c": float(DRAWS[i, 0]), "status": "ok", "reason": "",
            "settle_time_s": 1.0 + i / 7, "limit_cycle": False, "worker": "vm:1", "wall_s": 0.5,
            **extra}


def read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_rows_are_lines_on_disk_as_they_come_and_once_per_sample(tmp_path):
    store = Store.create(tmp_path, manifest())
    assert json.loads((tmp_path / MANIFEST).read_text()) == manifest()
    assert read(tmp_path / JOURNAL) == []  # the header only
    for n, i in enumerate([3, 0, 5], 1):
        assert store.add(row(i, reason="refused,\n twice" if i == 5 else ""))
        on_disk = read(tmp_path / JOURNAL)  # before close: a killed client keeps them
        assert [int(r["sample"]) for r in on_disk][-1] == i and len(on_disk) == n
    assert not store.add(row(3, status="failed"))  # a second row of sample 3 is not written
    assert len(read(tmp_path / JOURNAL)) == 3
    assert read(tmp_path / JOURNAL)[-1]["reason"] == "refused,  twice"  # one line a row
    assert store.done.tolist() == [True, False, False, True, False, True]
    store.close()


def test_the_table_is_sorted_typed_and_exact(tmp_path):
    store = Store.create(tmp_path, manifest())
    store.add(row(2, settle_time_s=math.inf, limit_cycle=True))
    store.add(row(0, status="failed", reason="doStep failed", settle_time_s=None,
                  limit_cycle=None))
    store.add(row(1, settle_time_s=0.1 + 0.2))
    table = store.finish()
    assert table.column_names == list(COLUMNS)
    assert table["sample"].to_pylist() == [0, 1, 2]
    on_disk = read(tmp_path / JOURNAL)
    assert [int(r["sample"]) for r in on_disk] == [0, 1, 2]
    assert [float(r["plant.F_c"]) for r in on_disk] == DRAWS[:3, 0].tolist()  # repr: exact
    data = pq.read_table(tmp_path / PARQUET).to_pydict()
    assert data == table.to_pydict()
    assert data["settle_time_s"] == [None, 0.1 + 0.2, math.inf]
    assert data["limit_cycle"] == [None, False, True] and data["reason"][0] == "doStep failed"
    assert str(pq.read_schema(tmp_path / PARQUET).field("limit_cycle").type) == "bool"
    assert not list(tmp_path.glob(".*.tmp"))  # written through temporary files, renamed


def test_a_torn_last_line_is_dropped_and_that_sample_runs_again(tmp_path):
    store = Store.create(tmp_path, manifest())
    store.add(row(4))
    store.add(row(1))
    store.close()
    with open(tmp_path / JOURNAL, "ab") as f:  # what a writer killed inside write() leaves
        f.write(b"2,2000.5333333333333,ok,,1.2")
    resumed = Store.resume(tmp_path, manifest(), DRAWS, PARAMETERS)
    assert np.flatnonzero(resumed.done).tolist() == [1, 4]
    resumed.add(row(2))
    table = resumed.finish()
    assert table["sample"].to_pylist() == [1, 2, 4]
    assert table["settle_time_s"].to_pylist() == [row(i)["settle_time_s"] for i in (1, 2, 4)]


WRITER = """
import sys, numpy as np
from orchestrator.studies.sweep_store import Store
sys.path.insert(0, sys.argv[2])
from test_sweep_store import manifest, row, DRAWS
store = Store.create(sys.argv[1], manifest(sampling__samples=100000))
i = 0
while True:  # as fast as it can, until it is killed
    store.add(row(i % 6, sample=i, reason="x" * (i % 3000)))
    i += 1
"""


def test_a_writer_killed_mid_append_leaves_whole_lines(tmp_path):
    """SIGKILL at a random moment of a writer appending rows of up to 3 kB (lines that cross
    page boundaries): every whole line reads back, the torn one (if any) is dropped."""
    folder = tmp_path / "c"
    process = subprocess.Popen([sys.executable, "-c", WRITER, str(folder),
                                os.path.dirname(__file__)], stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not (folder / JOURNAL).is_file() or (folder / JOURNAL).stat().st_size < 2_000_000:
        assert process.poll() is None, process.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.01)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    process.stderr.close()
    data = (folder / JOURNAL).read_bytes()
    whole = data.count(b"\n") - 1  # lines after the header
    draws = np.array([[DRAWS[i % 6, 0]] for i in range(100000)])
    resumed = Store.resume(folder, manifest(sampling__samples=100000), draws, PARAMETERS)
    assert int(resumed.done.sum()) == whole > 100
    assert np.all(resumed.done[:whole]) and not resumed.done[whole:].any()
    table = resumed.finish()
    assert table["reason"].to_pylist() == ["x" * (i % 3000) for i in range(whole)]


@pytest.mark.parametrize("change, expected", [
    ({"sampling__seed": 4}, "the campaign has sampling.seed = 3, this command 4"),
    ({"sampling__samples": 7}, "sampling.samples = 6, this command 7"),
    ({"scenario__digest": "abd"}, "the scenario is not the one the campaign ran"),
    ({"fmus__AgcPlant.fmu": "f01"}, "AgcPlant.fmu is not the FMU the campaign ran"),
    ({"fmus__RollStand.fmu": "f02"}, "the campaign ran without RollStand.fmu"),
    ({"fixed__plant": {"m_c": 1900.0}}, "fixed.plant.m_c = none, this command 1900.0"),
    ({"columns__h_2sigma_um": "float"}, "the table's columns are not the campaign's"),
    ({"kind": "coil"}, 'the campaign has kind = "loop", this command "coil"'),
])
def test_resume_refuses_another_campaign_in_one_line(tmp_path, change, expected):
    Store.create(tmp_path, manifest()).finish()
    with pytest.raises(CosimError) as error:
        Store.resume(tmp_path, manifest(**change), DRAWS, PARAMETERS)
    message = str(error.value)
    assert message.startswith(f"cannot resume {tmp_path}: ") and expected in message, message
    assert "\n" not in message and "another --output-dir" in message


def test_resume_refuses_rows_that_are_not_the_campaigns_draws(tmp_path):
    store = Store.create(tmp_path, manifest())
    store.add(row(1))
    store.add(row(2, **{"plant.F_c": float(DRAWS[2, 0]) + 1e-12}))  # not bit for bit
    store.close()
    with pytest.raises(CosimError, match="sample 2 has plant.F_c = .* not the campaign's draw"):
        Store.resume(tmp_path, manifest(), DRAWS, PARAMETERS)
    with pytest.raises(CosimError, match="holds no campaign"):
        Store.resume(tmp_path / "nothing", manifest(), DRAWS, PARAMETERS)


def test_a_folder_holds_one_campaign_and_one_writer(tmp_path):
    first = Store.create(tmp_path, manifest())
    with pytest.raises(CosimError, match="is in use by another sweep"):
        Store.resume(tmp_path, manifest(), DRAWS, PARAMETERS)
    first.add(row(0))
    first.finish()
    with pytest.raises(CosimError, match="holds a campaign already: continue it with --resume"):
        Store.create(tmp_path, manifest())
    again = Store.create(tmp_path, manifest(sampling__seed=9), overwrite=True)
    assert not again.done.any() and read(tmp_path / JOURNAL) == []
    assert not (tmp_path / PARQUET).exists()
    again.finish()


def test_encoding_reads_back_exactly():
    for value in (0.1 + 0.2, 1 / 3, -0.0, 5e-324, 1.7976931348623157e308, math.inf, -math.inf):
        assert float(sweep_store.encode(value)) == value
    assert sweep_store.encode(np.float64(1 / 3)) == repr(1 / 3)
    assert (sweep_store.encode(True), sweep_store.encode(np.bool_(False))) == ("True", "False")
    assert sweep_store.encode(None) == "" and sweep_store.encode(7) == "7"


def test_a_campaign_that_could_not_start_leaves_nothing(tmp_path):
    store = Store.create(tmp_path, manifest())
    store.discard()
    assert list(tmp_path.iterdir()) == []
    store = Store.create(tmp_path, manifest())  # the same command again
    store.add(row(0))
    with pytest.raises(CosimError, match="never discarded"):
        store.discard()
    store.finish()
    assert (tmp_path / MANIFEST).is_file()
