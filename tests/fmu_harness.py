"""A small fmpy driver for tests: one FMU instance, its log captured, values by name."""
from __future__ import annotations

import contextlib
import shutil

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, defaultCallbacks

from orchestrator.master.isolation import own_modules


class Harness:
    """Load ``path`` into its own unzip folder, instantiate, and keep every log message.

    ``messages`` holds ``(status, text)`` tuples; ``status`` is the FMI status of the message.
    """

    def __init__(self, path, instance_name="instance", unzipdir=None, isolate=True):
        self.md = read_model_description(str(path))
        self.unzipdir = unzipdir or extract(str(path))
        self._own_unzipdir = unzipdir is None
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages = []

        def logger(env, name, status, category, message):
            self.messages.append((status, message.decode("utf-8", "replace")))

        self._logger = fmi2CallbackLoggerTYPE(logger)  # keep a reference: C holds a pointer
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self.callbacks.freeMemory = defaultCallbacks.freeMemory
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        # the FMU's bundled code, not this process's source (orchestrator.master.isolation); without
        # ``isolate``, as a plain host does it (the binary's own behaviour, for its bug probes)
        with own_modules(self.unzipdir) if isolate else contextlib.nullcontext():
            self.fmu.instantiate(callbacks=self.callbacks, loggingOn=True)
        self.time = 0.0

    def start(self, start_values=None, start_time=0.0):
        """setupExperiment, set start values, enter and exit initialisation."""
        self.fmu.setupExperiment(startTime=start_time)
        self.set(**(start_values or {}))
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.time = start_time
        return self

    def set(self, **values):
        for name, value in values.items():
            self.fmu.setReal([self.vr[name]], [float(value)])

    def get(self, *names):
        values = self.fmu.getReal([self.vr[n] for n in names])
        return values[0] if len(names) == 1 else values

    def step(self, h):
        """doStep from the current time; returns the FMI status (0 ok), never raises."""
        try:
            self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        except FMICallException as exc:
            return exc.status
        self.time += h
        return 0

    def errors(self):
        """Texts of the messages logged with status error or worse."""
        return [text for status, text in self.messages if status >= 3]

    def close(self):
        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()
        if self._own_unzipdir:
            shutil.rmtree(self.unzipdir, ignore_errors=True)


def started_in_process(cls, **params):
    """A slave class instantiated in this process (no binary), parameters set, initialised."""
    slave = cls(instance_name="test")
    slave.setup_experiment(0.0)
    for name, value in params.items():
        slave.set_real([slave._by_name[name][1].value_reference], [value])
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    return slave


def started_with_references(cls, resources=None, **values):
    """A slave class instantiated in this process (no binary, its resources folder if given),
    ``values`` set in initialization mode, initialised; with its value references by name."""
    slave = cls(instance_name="test", resources=None if resources is None else str(resources),
                logger=None)
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    vr = {name: var.value_reference for name, (_, var) in slave._by_name.items()}
    slave.set_real([vr[n] for n in values], [float(v) for v in values.values()])
    slave.exit_initialization_mode()
    return slave, vr


def closed_loop(plant, pvr, ctrl, cvr, steps, dt=1e-3, each=None):
    """The plant and a position controller (started slaves, their value references) stepped
    ``steps`` times as a Gauss-Seidel master steps them: the measured outputs to the
    controller, its step, its command to the plant, the plant's step; ``each()`` after each."""
    for k in range(steps):
        t = k * dt
        ctrl.set_real([cvr[n] for n in ("x", "xdot", "p_L")],
                      plant.get_real([pvr[n] for n in ("x_m", "xdot_m", "p_L_m")]))
        assert ctrl.do_step(t, dt) is True
        plant.set_real([pvr["v"]], ctrl.get_real([cvr["v"]]))
        assert plant.do_step(t, dt) is True
        if each is not None:
            each()
