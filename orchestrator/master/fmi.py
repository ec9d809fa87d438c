"""A thin layer over fmpy's ``FMU2Slave`` and ``FMU3Slave``: one Co-Simulation instance.

:class:`Fmu` loads and instantiates an FMU, resolves variable names to value references once
(unknown names are refused with the closest matches), routes the FMU's log messages to a Python
:mod:`logging` logger named ``fmu.<instance>`` and keeps the last ones for error reports. The
master loop uses :meth:`Fmu.fast_calls`: the raw ``fmi2SetReal``/``fmi2DoStep``/``fmi2GetReal``
entry points with untyped pointer arguments, so one call costs one ctypes transition and no list
conversion; the caller checks the returned status. An FMI 3.0 FMU is driven the same way: the
version is read from its modelDescription, its ``Float64`` variables are the Reals of the master,
and its ``fmi3SetFloat64``/``fmi3DoStep``/``fmi3GetFloat64`` are given the FMI 2 call shapes.

Any failure is a :class:`CosimError`, the one exception class of the orchestrator.
"""
from __future__ import annotations

import atexit
import ctypes
import difflib
import logging
import math
import shutil
import tempfile
import weakref
from collections import deque
from pathlib import Path

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import FMU3Slave

from orchestrator.master.isolation import own_modules

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
#: FMI status -> logging level of the FMU's messages
LEVELS = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL,
          logging.INFO)
#: untyped prototypes of the hot calls: pointers go in as plain integers
_GET_SET_REAL = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                                 ctypes.c_void_p)
_DO_STEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                            ctypes.c_int)
#: FMI 3: fmi3Get/SetFloat64 also take nValues, fmi3DoStep returns its flags through pointers
_GET_SET_FLOAT64 = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p,
                                    ctypes.c_size_t, ctypes.c_void_p, ctypes.c_size_t)
_DO_STEP3 = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                             ctypes.c_bool, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                             ctypes.c_void_p)
#: the hot calls of each API, SetReal, DoStep and GetReal (FMI 3: of Float64), as the master's
#: loops make them and name them in messages
HOT_CALLS = {"fmi2": ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal"),
             "fmi3": ("fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64")}
#: fmpy's variable types that the master treats as Real (FMI 2 Real, FMI 3 Float64)
REAL_TYPES = ("Real", "Float64")


#: live instances by name: pythonfmu 0.7.0 sends every FMU's messages through the callbacks of
#: the last one instantiated, so messages are dispatched on the instance name they carry.
_INSTANCES: "weakref.WeakValueDictionary[str, Fmu]" = weakref.WeakValueDictionary()
_SHARED: list = []  # the one callbacks struct, kept alive for the process (FMUs may hold it)


def _on_message(env, instance, status, category, message):
    name = instance.decode("utf-8", "replace") if instance else "?"
    text = message.decode("utf-8", "replace") if message else ""
    fmu = _INSTANCES.get(name)
    if fmu is not None:
        fmu._log(status, text)
    else:
        logging.getLogger(f"fmu.{name}").log(
            LEVELS[status] if 0 <= status < len(LEVELS) else logging.ERROR, "%s", text)


def _callbacks():
    """The process-wide ``fmi2CallbackFunctions`` whose logger dispatches to :class:`Fmu`."""
    if not _SHARED:
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(_on_message)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:  # formats the variadic message in C (ctypes cannot pass varargs to Python)
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(ctypes.byref(callbacks))
        except Exception:  # noqa: BLE001 - messages then arrive unformatted, still logged
            pass
        _SHARED.append(callbacks)
    return _SHARED[0]


_EXTRACTED: dict = {}  # (path, size, mtime) -> unzip folder, one per FMU file and process


def _extracted(path: Path) -> str:
    """The folder ``path`` is unzipped to, once per process and FMU file.

    Instances of one FMU share its library, which is never unloaded: fmpy's ``freeInstance``
    unloads it (``dlclose``), and pythonfmu 0.7.0 binaries corrupt the heap when unloaded and
    loaded again (see ``fmu_common/pythonfmu_workarounds.py``). Reusing the folder also saves the
    extraction on every run.
    """
    stat = path.stat()
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    if key not in _EXTRACTED:
        folder = tempfile.mkdtemp(prefix=f"{path.stem}-")
        if not _EXTRACTED:
            atexit.register(lambda: [shutil.rmtree(d, ignore_errors=True)
                                     for d in _EXTRACTED.values()])
        _EXTRACTED[key] = extract(str(path), unzipdir=folder)
    return _EXTRACTED[key]


class CosimError(Exception):
    """Any error of the orchestrator: a missing FMU, an unknown name, a bad step, a failed call."""


def read_description(path, name: str = ""):
    """fmpy's model description of the FMU ``path``; a CosimError for a missing file, a
    truncated archive, a broken ``modelDescription.xml`` or anything else fmpy cannot read."""
    path = Path(path)
    label = f"{name}: " if name else ""
    if not path.is_file():
        raise CosimError(f"{label}FMU {path} not found")
    try:
        return read_model_description(str(path))
    except Exception as error:  # noqa: BLE001 - BadZipFile, XMLSyntaxError, KeyError, ...
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise CosimError(f"{label}cannot read {path}: {type(error).__name__}: {reason}") \
            from error


def close_matches(name: str, candidates) -> str:
    """`` (did you mean a, b?)`` for the closest of ``candidates``, or an empty string."""
    matches = difflib.get_close_matches(name, list(candidates), n=4, cutoff=0.5)
    return f" (did you mean {', '.join(matches)}?)" if matches else ""


def is_real(variable) -> bool:
    """True for an fmpy variable the master reads and writes as a double."""
    return variable.type in REAL_TYPES


class Fmu:
    """One instance ``name`` of the FMI 2.0 or 3.0 Co-Simulation FMU at ``path``.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` archive.
    name : str
        Instance name, used in messages and for the logger ``fmu.<name>``.
    keep_log : int
        How many of the FMU's last log messages :attr:`recent_log` keeps.
    """

    def __init__(self, path, name: str, keep_log: int = 50):
        self.path = Path(path)
        self.name = name
        self.description = read_description(self.path, name)
        version = self.description.fmiVersion
        if version not in ("2.0", "3.0") or self.description.coSimulation is None:
            raise CosimError(f"{name}: {self.path.name} is not an FMI 2.0 or 3.0 Co-Simulation "
                             "FMU")
        #: "fmi2" or "fmi3", the prefix of the FMI calls
        self.api = "fmi3" if version == "3.0" else "fmi2"
        self.variables = {v.name: v for v in self.description.modelVariables}
        self.logger = logging.getLogger(f"fmu.{name}")
        self.recent_log: deque[str] = deque(maxlen=keep_log)
        self.errors_logged = 0      # messages of status Error or worse, since instantiation
        self._slave = None
        self._unzipdir = _extracted(self.path)
        _INSTANCES[name] = self
        kwargs = dict(guid=self.description.guid, unzipDirectory=self._unzipdir,
                      modelIdentifier=self.description.coSimulation.modelIdentifier,
                      instanceName=name)
        try:
            if self.api == "fmi3":  # one logger per instance: FMI 3 messages carry no name
                me = weakref.ref(self)

                def on_message(env, status, category, message):
                    fmu = me()
                    if fmu is not None:
                        fmu._log(status, message.decode("utf-8", "replace") if message else "")
                self._slave = FMU3Slave(**kwargs)
                with own_modules(self._unzipdir):  # the FMU's own Python, not this process's
                    self._slave.instantiate(loggingOn=True, logMessage=on_message)
            else:
                self._callbacks = _callbacks()
                self._slave = FMU2Slave(**kwargs)
                with own_modules(self._unzipdir):
                    self._slave.instantiate(callbacks=self._callbacks, loggingOn=True)
        except Exception as error:
            self.close()
            raise CosimError(f"{name}: cannot instantiate {self.path.name}: {error}") from error
        self.component = self._slave.component
        self.logger.debug("instantiated %s (%s, guid %s)", self.path.name,
                          self.description.modelName, self.description.guid)
        # pythonfmu 0.7.0 delivers messages logged in the slave's __init__ only at the next call,
        # and its fmi2FreeInstance crashes on messages still queued: flush them now.
        empty = (ctypes.c_double * 1)()
        self.fast_calls()[2](self.component, (ctypes.c_uint * 1)(), 0, ctypes.addressof(empty))

    # ---- logging ----------------------------------------------------------------------
    def _log(self, status: int, text: str) -> None:
        label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        if status >= 3:
            self.errors_logged += 1
        self.recent_log.append(f"[{label}] {text}")
        self.logger.log(LEVELS[status] if 0 <= status < len(LEVELS) else logging.ERROR, "%s", text)

    def log_tail(self, n: int = 10) -> str:
        """The last ``n`` log messages, one a line (for error reports)."""
        lines = list(self.recent_log)[-n:]
        return "\n".join(f"  {line}" for line in lines) if lines else "  (no log messages)"

    def _fail(self, call: str, error) -> CosimError:
        return CosimError(f"{self.name}: {call} failed ({error}); last log messages:\n"
                          f"{self.log_tail()}")

    # ---- variables --------------------------------------------------------------------
    def variable(self, name: str):
        """The fmpy ``ScalarVariable`` called ``name``; unknown names list close matches."""
        try:
            return self.variables[name]
        except KeyError:
            raise CosimError(f"{self.name} has no variable {name!r}"
                             f"{close_matches(name, self.variables)}") from None

    def names(self, causality: str, type_: str | None = "Real") -> list[str]:
        """Names of the variables of ``causality`` (and ``type_``), in model order."""
        return [v.name for v in self.description.modelVariables
                if v.causality == causality and (type_ is None or v.type == type_
                                                 or type_ == "Real" and is_real(v))]

    def set(self, name: str, value) -> None:
        """Set one variable by name, with the call of its type (Real, Integer, Boolean, String)."""
        var = self.variable(name)
        setter, convert = self._accessors(var.type)[1:]
        self.logger.debug("set %s = %r", name, value)
        try:
            setter([var.valueReference], [convert(value)])
        except (TypeError, ValueError) as error:
            raise CosimError(f"{self.name}.{name} = {value!r}: not a {var.type}") from error
        except Exception as error:
            raise self._fail(f"setting {name} = {value!r}", error) from error

    def get(self, name: str):
        """The value of one variable by name."""
        var = self.variable(name)
        getter = self._accessors(var.type)[0]
        try:
            return getter([var.valueReference])[0]
        except Exception as error:
            raise self._fail(f"getting {name}", error) from error

    def _accessors(self, type_: str):
        """``(get, set, convert)`` of fmpy's slave for variables of ``type_``."""
        s = self._slave
        if self.api == "fmi3":
            name = {"Enumeration": "Int64"}.get(type_, type_)
            convert = float if name.startswith("Float") else bool if name == "Boolean" \
                else str if name == "String" else int
            return getattr(s, f"get{name}"), getattr(s, f"set{name}"), convert
        if type_ == "Real":
            return s.getReal, s.setReal, float
        if type_ in ("Integer", "Enumeration"):
            return s.getInteger, s.setInteger, int
        if type_ == "Boolean":
            return s.getBoolean, s.setBoolean, bool
        return s.getString, s.setString, str

    def value_references(self, names) -> ctypes.Array:
        """A ctypes ``fmi2ValueReference`` array for the Real variables ``names``."""
        refs = []
        for name in names:
            var = self.variable(name)
            if not is_real(var):
                raise CosimError(f"{self.name}.{name} is {var.type}, not Real")
            refs.append(var.valueReference)
        return (ctypes.c_uint * max(len(refs), 1))(*refs)

    # ---- calling sequence ---------------------------------------------------------------
    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        """``fmi2SetupExperiment`` then ``fmi2EnterInitializationMode`` (FMI 3: the times go
        to ``fmi3EnterInitializationMode``)."""
        self.logger.debug("%s: setup (start %r, stop %r) and enter initialization mode",
                          self.api, start_time, stop_time)
        try:
            if self.api == "fmi3":
                self._slave.enterInitializationMode(startTime=start_time, stopTime=stop_time)
                return
            self._slave.setupExperiment(startTime=start_time, stopTime=stop_time)
            self._slave.enterInitializationMode()
        except Exception as error:
            raise self._fail("initialisation", error) from error

    def exit_initialization(self) -> None:
        self.logger.debug("fmi2ExitInitializationMode")
        try:
            self._slave.exitInitializationMode()
        except Exception as error:
            raise self._fail(f"{self.api}ExitInitializationMode", error) from error

    def fast_calls(self):
        """``(set_real, do_step, get_real)``: raw entry points, status returned, not raised.

        ``set_real(component, vr_array, n, values_address)`` and the same for ``get_real``
        take the address of a C double array (``ctypes.addressof`` or a numpy buffer address);
        ``do_step(component, t, h, 1)``. For FMI 3 these are small closures over the FMI 3
        calls, with ``nValues = n`` and the flags of ``fmi3DoStep`` in a buffer of this object.
        """
        dll = self._slave.dll
        set_name, step_name, get_name = HOT_CALLS[self.api]
        if self.api == "fmi2":
            return (_GET_SET_REAL((set_name, dll)), _DO_STEP((step_name, dll)),
                    _GET_SET_REAL((get_name, dll)))
        set64 = _GET_SET_FLOAT64((set_name, dll))
        get64 = _GET_SET_FLOAT64((get_name, dll))
        step3 = _DO_STEP3((step_name, dll))
        # eventHandlingNeeded, terminateSimulation, earlyReturn, then lastSuccessfulTime
        self._step_flags = flags = (ctypes.c_double * 4)()
        base = ctypes.addressof(flags)
        event, stop, early, last = base, base + 8, base + 16, base + 24

        def set_real(c, vr, n, address):
            return set64(c, vr, n, address, n)

        def get_real(c, vr, n, address):
            return get64(c, vr, n, address, n)

        def do_step(c, t, h, no_set_state_prior):
            return step3(c, t, h, no_set_state_prior, event, stop, early, last)
        return set_real, do_step, get_real

    def entry_points(self) -> dict:
        """The addresses of the hot calls (:data:`HOT_CALLS`), for the compiled stepping loop:
        ``set``, ``step``, ``get``; ``fmi3``; and ``hold_gil``: true for a pythonfmu FMU, whose
        binary takes the GIL in each call from the calling thread, so that releasing it before
        the call is only a cost (``orchestrator/master/_stepper.pyx``)."""
        dll = self._slave.dll
        address = [ctypes.cast(getattr(dll, n), ctypes.c_void_p).value
                   for n in HOT_CALLS[self.api]]
        tool = self.description.generationTool or ""
        return {"set": address[0], "step": address[1], "get": address[2],
                "fmi3": self.api == "fmi3", "hold_gil": tool.startswith("PythonFMU")}

    def step_error(self, status: int, time: float) -> CosimError:
        """The error for a ``fmi2DoStep`` at ``time`` that returned ``status``."""
        label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        return CosimError(f"{self.name}: {self.api}DoStep at t = {time:.9g} s returned {label}; "
                          f"last log messages:\n{self.log_tail()}")

    def terminate(self) -> None:
        self.logger.debug("fmi2Terminate")
        try:
            self._slave.terminate()
        except Exception as error:
            raise self._fail(f"{self.api}Terminate", error) from error

    def reset(self) -> None:
        """``fmi2Reset``: back to the instantiated state with the FMU's default values."""
        try:
            with own_modules(self._unzipdir):  # a binding may create the slave again
                self._slave.reset()
        except Exception as error:
            raise self._fail(f"{self.api}Reset", error) from error

    def close(self) -> None:
        """Free the instance (idempotent); its library and extracted files stay for reuse."""
        if self._slave is not None and self._slave.component is not None:
            try:  # the library stays loaded: see _extracted
                getattr(self._slave, f"{self.api}FreeInstance")(self._slave.component)
            except Exception:  # noqa: BLE001 - closing must not hide the original error
                pass
            self._slave.component = None
        self._slave = None
        if _INSTANCES.get(self.name) is self:
            del _INSTANCES[self.name]

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return f"Fmu({str(self.path)!r}, {self.name!r})"


def check_finite(name: str, value: float) -> float:
    """``value`` as a float; a CosimError naming ``name`` when it is not a finite number."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise CosimError(f"{name} = {value!r} is not a number") from None
    if not math.isfinite(value):
        raise CosimError(f"{name} = {value!r} is not finite")
    return value
