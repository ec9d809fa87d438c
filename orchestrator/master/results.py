"""A run's recording: one preallocated 2-D array, a column per ``<instance>.<variable>``.

Row ``k`` holds the time ``t_k`` and every recorded output at ``t_k`` (row 0 is the state after
initialisation). The CSV follows ``fmpy.util.write_csv``: comma-separated, a header of quoted
names whose first is ``"time"``, values written as the shortest text that reads back exactly,
so ``fmpy.util.read_csv`` loads it as it would an fmpy result.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from orchestrator.master.fmi import CosimError, close_matches


class Result:
    """Recorded time series: ``result["plant.x"]`` is a column (a view), ``result.time`` the time.

    Parameters
    ----------
    names : sequence of str
        Column names, the first being ``"time"``.
    data : numpy.ndarray
        ``(rows, len(names))`` float64 array; kept, not copied.
    meta : dict, optional
        What produced it (scenario, controller, step size, ...), written nowhere but kept.
    """

    def __init__(self, names, data: np.ndarray, meta: dict | None = None):
        self.names = list(names)
        if self.names[:1] != ["time"]:
            raise CosimError("the first column of a result must be 'time'")
        if data.ndim != 2 or data.shape[1] != len(self.names):
            raise CosimError(f"result data of shape {data.shape} does not match "
                             f"{len(self.names)} names")
        self.data = data
        self.meta = dict(meta or {})
        self._index = {name: i for i, name in enumerate(self.names)}

    @property
    def time(self) -> np.ndarray:
        return self.data[:, 0]

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self._index[name]]
        except KeyError:
            raise CosimError(f"no recorded variable {name!r}"
                             f"{close_matches(name, self.names)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def __len__(self) -> int:
        return self.data.shape[0]

    def to_structured(self) -> np.ndarray:
        """The recording as a structured array, the form fmpy's ``simulate_fmu`` returns."""
        out = np.empty(len(self), dtype=[(name, np.float64) for name in self.names])
        for i, name in enumerate(self.names):
            out[name] = self.data[:, i]
        return out

    def write_csv(self, path) -> Path:
        """Write the recording as CSV (fmpy's conventions); the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", newline="") as f:
            f.write(",".join(f'"{name}"' for name in self.names) + "\n")
            for row in self.data.tolist():  # repr of a float is its shortest exact text
                f.write(",".join(map(repr, row)) + "\n")
        return path


def read_csv(path) -> Result:
    """Read a CSV written by :meth:`Result.write_csv` (or by fmpy) back into a Result."""
    path = Path(path)
    if not path.is_file():
        raise CosimError(f"result file {path} not found")
    with open(path) as f:
        header = f.readline().strip()
    names = [name.strip().strip('"') for name in header.split(",")]
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return Result(names, data)
