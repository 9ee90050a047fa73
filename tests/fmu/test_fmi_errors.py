"""Bad input to the FMU gives an FMI error status with a message naming it, never a crash of the master."""
from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException

FMI_ERROR, FMI_FATAL = 3, 4
H = 1e-3


def _refused(call) -> int:
    with pytest.raises(FMICallException) as info:
        call()
    return info.value.status


def test_nan_input_negative_pressure_and_a_step_the_plant_cannot_honour(master):
    m = master("errors")
    m.init()
    m.fmu.doStep(0.0, H)
    t1 = m.get(["t"])[0]
    # a step that is not a whole multiple of the plant step fixed by the first one
    assert _refused(lambda: m.fmu.doStep(H, 0.7 * H)) == FMI_ERROR
    assert "not a whole multiple of the plant step" in m.messages(FMI_ERROR)
    assert _refused(lambda: m.fmu.doStep(H, 0.0)) == FMI_ERROR
    # a NaN command: refused, state unchanged
    m.set({"primary_torque_Nm": math.nan})
    assert _refused(lambda: m.fmu.doStep(H, H)) == FMI_ERROR
    assert "primary_torque_Nm = nan" in m.messages(FMI_ERROR)
    assert m.get(["t"])[0] == t1
    m.set({"primary_torque_Nm": 5.0, "secondary_pressure_Pa": -1.0})
    assert _refused(lambda: m.fmu.doStep(H, H)) == FMI_ERROR
    assert "secondary_pressure_Pa = -1.0 Pa (negative)" in m.messages(FMI_ERROR)
    # fixed again: the plant goes on, and a multiple of the first step is honoured
    m.set({"secondary_pressure_Pa": 2.0e6})
    m.fmu.doStep(H, 2 * H)
    assert m.get(["t"])[0] == pytest.approx(3 * H, rel=1e-12)


def test_out_of_range_parameter_fails_initialisation_with_its_name(master):
    m = master("bad_parameter")
    m.fmu.setFloat64([m.vr["friction.mu_dynamic"]], [5.0])
    status = _refused(m.init)
    # pythonfmu3 turns a Python exception in exitInitializationMode into fmi3Fatal (no way to return fmi3Error)
    assert status in (FMI_ERROR, FMI_FATAL)
    assert "friction.mu_dynamic" in m.messages(FMI_ERROR), m.messages()
