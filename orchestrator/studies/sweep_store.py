"""A campaign's folder on disk: what it is, its rows as they come, its table at the end.

A campaign folder holds:

* ``campaign.json`` -- the manifest: the kind of campaign, what its rows depend on (the
  scenario or coil and its content digest, the FMUs' content digests, the fixed start values,
  the sampling: method, seed, number of samples, ranges) and the table's columns. Written once,
  atomically, before the first row; a resume compares it part by part with what would run now
  and refuses at the first difference.
* ``samples.csv`` -- the journal while the campaign runs: one line a finished sample, in the
  order they finish, each line one ``write()`` to a file opened for appending, so a client
  killed at any moment leaves whole lines and at most one torn last line, which a resume
  drops (that sample runs again). At the end it is rewritten in sample order (to a temporary
  file, then renamed over it), and ``samples.parquet`` is written beside it the same way.

Values are written so that they read back exactly: floats as ``repr`` (shortest round trip,
``inf`` and ``nan`` included), booleans as ``True``/``False``, a missing value as an empty
field. The client keeps no rows: the journal is read back (by pyarrow, as typed columns) only
to find the finished samples when resuming and to write the sorted table at the end.
"""
from __future__ import annotations

import csv
import io
import json
import os
import time
from pathlib import Path

import numpy as np

from orchestrator.master.fmi import CosimError

MANIFEST = "campaign.json"
JOURNAL = "samples.csv"
PARQUET = "samples.parquet"
LOCK = ".campaign.lock"
#: the kinds of a column: how it is written and read back
KINDS = ("int", "float", "bool", "str")
#: the journal is made durable (fsync) at most this often, seconds: a killed client loses
#: nothing either way; a machine that loses power loses at most this much
SYNC_EVERY = 2.0


def _arrow():
    try:
        import pyarrow
        import pyarrow.csv
        import pyarrow.parquet  # noqa: F401 - the submodules the store uses
    except ImportError as error:
        raise CosimError("a campaign needs pyarrow (pip install 'agc-cosim[sweep]')") from error
    return pyarrow


def write_atomically(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file renamed over it: a reader (or a
    killed writer) sees the old file or the new one, never half of one."""
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def encode(value) -> str:
    """One field of the journal: exact floats, ``True``/``False``, ``""`` for missing."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "True" if value else "False"
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, str):  # one physical line a row: a reason never breaks the line
        return " ".join(value.splitlines())
    return str(value)


class Store:
    """The folder of one campaign: its manifest, its journal and its final table.

    Use :meth:`create` for a new campaign and :meth:`resume` to continue one; then
    :meth:`add` each finished row, :meth:`close`, and :meth:`table` for the sorted table.
    """

    def __init__(self, folder: Path, manifest: dict, done: np.ndarray, lock: "_Lock"):
        self.folder = Path(folder)
        self.manifest = manifest
        self.columns = list(manifest["columns"])
        self.kinds = dict(manifest["columns"])
        #: done[i]: sample i has its row in the table (ran, or failed with its reason)
        self.done = done
        self._lock = lock
        self._fd = os.open(self.folder / JOURNAL, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        self._synced = time.monotonic()

    # ---- opening ------------------------------------------------------------------------
    @classmethod
    def create(cls, folder: Path, manifest: dict, overwrite: bool = False) -> "Store":
        """A new campaign in ``folder``; a folder that holds one is refused unless
        ``overwrite`` (its table and manifest are then replaced)."""
        folder = Path(folder)
        existing = folder / MANIFEST
        if existing.is_file() and not overwrite:
            raise CosimError(f"{folder} holds a campaign already: continue it with --resume "
                             f"{folder}, or start again with --overwrite")
        folder.mkdir(parents=True, exist_ok=True)
        lock = _Lock(folder / LOCK)  # no other client may be writing it while it is replaced
        try:
            for name in (PARQUET, JOURNAL):
                (folder / name).unlink(missing_ok=True)
            write_atomically(folder / JOURNAL, _header(manifest).encode())
            write_atomically(existing, (json.dumps(manifest, indent=2) + "\n").encode())
            return cls(folder, manifest, np.zeros(manifest["sampling"]["samples"], dtype=bool),
                       lock)
        except BaseException:
            lock.close()
            raise

    @classmethod
    def resume(cls, folder: Path, manifest: dict, draws: np.ndarray,
               parameters: list[str]) -> "Store":
        """The campaign in ``folder``, if ``manifest`` (what would run now) is the one it
        started with and its rows are its own draws; else a CosimError of one line."""
        folder = Path(folder)
        path = folder / MANIFEST
        if not path.is_file():
            raise CosimError(f"cannot resume {folder}: it holds no campaign ({MANIFEST} is "
                             "missing)")
        try:
            started = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise CosimError(f"cannot resume {folder}: {MANIFEST} is unreadable ({error})") \
                from None
        difference = first_difference(started, manifest)
        if difference:
            raise CosimError(f"cannot resume {folder}: {difference}; start a new campaign in "
                             "another --output-dir")
        lock = _Lock(folder / LOCK)
        try:
            _drop_torn_line(folder / JOURNAL, _header(manifest))
            return cls(folder, started, _finished(folder, manifest, draws, parameters), lock)
        except BaseException:
            lock.close()
            raise

    # ---- writing ------------------------------------------------------------------------
    def add(self, row: dict) -> bool:
        """Append ``row`` as one line; False (and nothing written) if its sample has a row."""
        i = int(row["sample"])
        if self.done[i]:
            return False
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerow(
            [encode(row.get(c)) for c in self.columns])
        data = buffer.getvalue().encode()
        while data:  # one write() a row; a short write (a full disk) is finished or raises
            data = data[os.write(self._fd, data):]
        self.done[i] = True
        if time.monotonic() - self._synced > SYNC_EVERY:
            os.fsync(self._fd)
            self._synced = time.monotonic()
        return True

    def close(self) -> None:
        """Close the journal and let the folder go (another client may resume it)."""
        if self._fd is not None:
            os.fsync(self._fd)
            os.close(self._fd)
            self._fd = None
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def discard(self) -> None:
        """Remove a campaign that has no row yet (it could not start): its folder is as if it
        had never been."""
        if self.done.any():
            raise CosimError(f"{self.folder}: a campaign with rows is never discarded")
        self.close()
        for name in (MANIFEST, JOURNAL, LOCK):
            (self.folder / name).unlink(missing_ok=True)

    # ---- the table ----------------------------------------------------------------------
    def finish(self):
        """Close the journal, rewrite it in sample order and write ``samples.parquet``, each
        atomically; the sorted table (a ``pyarrow.Table``)."""
        pa = _arrow()
        self.close()
        lock = _Lock(self.folder / LOCK)
        try:
            table = read_journal(self.folder / JOURNAL, self.kinds)
            order = np.argsort(table["sample"].to_numpy(), kind="stable")
            table = table.take(pa.array(order))
            write_atomically(self.folder / JOURNAL, _csv_bytes(table, self.columns))
            sink = pa.BufferOutputStream()
            pa.parquet.write_table(table, sink)
            write_atomically(self.folder / PARQUET, sink.getvalue().to_pybytes())
        finally:
            lock.close()
        return table


def _header(manifest: dict) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(list(manifest["columns"]))
    return buffer.getvalue()


def _csv_bytes(table, columns) -> bytes:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for batch in table.to_batches(max_chunksize=4096):
        data = batch.to_pydict()
        writer.writerows(zip(*([encode(v) for v in data[c]] for c in columns)))
    return buffer.getvalue().encode()


def read_journal(path: Path, kinds: dict):
    """The rows of a journal as a typed ``pyarrow.Table`` (a torn last line left out), one
    row per sample: should a sample appear twice, its first row is kept."""
    pa = _arrow()
    types = {"int": pa.int64(), "float": pa.float64(), "bool": pa.bool_(), "str": pa.string()}
    data = Path(path).read_bytes()
    end = data.rfind(b"\n") + 1
    options = pa.csv.ConvertOptions(
        column_types={c: types[k] for c, k in kinds.items()}, true_values=["True"],
        false_values=["False"], null_values=[""], strings_can_be_null=False,
        include_columns=list(kinds))
    try:
        table = pa.csv.read_csv(pa.BufferReader(data[:end]), convert_options=options,
                                read_options=pa.csv.ReadOptions(block_size=1 << 22))
    except pa.ArrowInvalid as error:
        raise CosimError(f"{path}: not a table of this campaign ({error})") from None
    samples = table["sample"].to_numpy()
    _, first = np.unique(samples, return_index=True)
    return table if len(first) == len(samples) else table.take(pa.array(np.sort(first)))


def _drop_torn_line(path: Path, header: str) -> None:
    """Cut a last line that a killed writer left without its end (that sample runs again)."""
    if not path.is_file():
        write_atomically(path, header.encode())
        return
    with open(path, "rb+") as f:
        data = f.read()
        if not data.startswith(header.encode()):
            raise CosimError(f"cannot resume {path.parent}: {path.name} does not have the "
                             "columns of its campaign")
        end = data.rfind(b"\n") + 1
        if end < len(data):
            f.truncate(end)


def _finished(folder: Path, manifest: dict, draws: np.ndarray, parameters: list[str]):
    """``done[i]`` for every sample of the journal, after checking that each row holds the
    parameter values the campaign draws for its sample (bit for bit)."""
    n = manifest["sampling"]["samples"]
    kinds = {c: manifest["columns"][c] for c in ["sample"] + parameters}
    table = read_journal(folder / JOURNAL, kinds)
    samples = table["sample"].to_numpy()
    done = np.zeros(n, dtype=bool)
    if not len(samples):
        return done
    if samples.min() < 0 or samples.max() >= n:
        raise CosimError(f"cannot resume {folder}: {JOURNAL} has sample {samples.max()}, "
                         f"outside the campaign's 0..{n - 1}")
    for j, name in enumerate(parameters):
        values = table[name].to_numpy(zero_copy_only=False)
        wrong = np.flatnonzero(values != draws[samples, j])
        if len(wrong):
            k = wrong[0]
            raise CosimError(f"cannot resume {folder}: sample {samples[k]} has {name} = "
                             f"{values[k]!r} in {JOURNAL}, not the campaign's draw "
                             f"{draws[samples[k], j]!r}: the table is not this campaign's")
    done[samples] = True
    return done


def first_difference(started: dict, now: dict, where: str = "") -> str:
    """A sentence for the first part in which the manifest ``now`` differs from ``started``
    (``""`` if none): the scenario, an FMU, the sampling, a start value, the columns."""
    for key in list(started) + [k for k in now if k not in started]:
        path = f"{where}.{key}" if where else key
        a, b = started.get(key), now.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            found = first_difference(a, b, path)
            if found:
                return found
        elif a != b:
            return _describe(path, a, b)
    return ""


def _describe(path: str, started, now) -> str:
    top, _, rest = path.partition(".")
    if top == "fmus":
        if started is None or now is None:
            return f"the campaign ran {'without' if started is None else 'with'} {rest}"
        return f"{rest} is not the FMU the campaign ran (its content changed since)"
    if path.endswith(".digest"):
        return f"the {top} is not the one the campaign ran (its content changed since)"
    if top == "columns":
        return "the table's columns are not the campaign's (the metrics changed since)"
    def text(value):
        return "none" if value is None else json.dumps(value)

    return f"the campaign has {path} = {text(started)}, this command {text(now)}"


class _Lock:
    """An exclusive lock on a campaign folder (``flock``), released when closed or when the
    process dies, however it dies."""

    def __init__(self, path: Path):
        self.fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock, one client a folder is then the user's care
            return
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self.fd)
            raise CosimError(f"{path.parent} is in use by another sweep (it holds "
                             f"{path.name}); wait for it, or stop it") from None

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # releases the lock
            self.fd = None

