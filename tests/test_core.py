"""The version-neutral slave core (``fmu_common/core.py``): binding-free, and ``model_of``."""
from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import ROOT
from fmu_common.core import SlaveCore, is_adapter, model_of
from fmu_common.fmi3 import Fmi3Slave
from fmu_common.slave import GuardedSlave
from fmu_common.variables import Var
from fmu_plant.sensors import MeasuredPlant
from fmu_controller.pid_fmu import PidController
from fmu_plant.agc_plant_fmu import AgcPlant


def test_core_imports_neither_binding():
    code = ("import sys, fmu_common.core; "
            "print(sorted(m for m in sys.modules if m.startswith('pythonfmu')))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, check=True)
    assert proc.stdout.strip() == "[]"


def test_adapters_are_marked_and_models_are_not():
    assert is_adapter(GuardedSlave) and is_adapter(Fmi3Slave)
    assert not is_adapter(AgcPlant) and not is_adapter(SlaveCore)


def test_model_of_drops_the_fmi2_adapter_and_keeps_the_model():
    model = model_of(AgcPlant)
    # AgcPlant derives from PlantSlave, GuardedSlave on the record of the plant's variables:
    # rebuilt on SlaveCore, the record (not a slave class) kept
    assert model.__name__ == "AgcPlantModel" and model.__mro__[1].__name__ == "PlantSlave"
    assert model.__mro__[1].__bases__ == (SlaveCore, MeasuredPlant)
    assert GuardedSlave not in model.__mro__
    assert model.INPUTS == AgcPlant.INPUTS and model.description == AgcPlant.description
    assert model.step.__code__ is AgcPlant.step.__code__  # the same code, not a copy


class Mixin:
    """Not a slave class: kept as it is."""

    def extra(self):
        return "mixin"


class Base(Mixin, GuardedSlave):
    OUTPUTS = (Var("y", "1", 0.0, "output"),)

    def validate(self):
        return super().validate() + ["from Base"]


class Leaf(Base):
    def validate(self):
        return super().validate() + ["from Leaf"]


def test_model_of_points_zero_argument_super_at_the_new_hierarchy():
    leaf3 = type("Leaf3", (model_of(Leaf), Fmi3Slave), {})
    slave = leaf3(instance_name="t")
    assert slave.validate() == ["from Base", "from Leaf"]
    assert slave.extra() == "mixin" and isinstance(slave, Mixin)
    names = [c.__name__ for c in leaf3.__mro__]
    assert names.index("Base") < names.index("Fmi3Slave") < names.index("SlaveCore")
    assert GuardedSlave not in leaf3.__mro__


def test_fmi3_class_keeps_description_and_experiment():
    """pythonfmu3's base __init__ sets them to None on the instance: the adapter restores them."""
    pid3 = type("PidController", (model_of(PidController), Fmi3Slave), {})
    slave = pid3(instance_name="t")
    assert slave.description == PidController.description
    assert slave.author == "agc-cosim developers"
    assert slave.default_experiment.stop_time == 3.0
    assert [v.name for v in slave.vars.values()][-1] == "time"


def test_model_of_refuses_a_class_that_is_not_a_slave():
    with pytest.raises(TypeError, match="not an agc-cosim slave class"):
        model_of(Mixin)
