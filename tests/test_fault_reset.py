"""The cores' side of the managed bring-up and of the fault reset (docs/faults.md "Fault reset"): a
deactivated block's bridges are off without a fault (state inactive, level OK) and on again after
release; a latched trip is cleared by ``clear_trip`` once ``trip_cause`` says its cause is gone."""

from __future__ import annotations

from scara_common.faults import INACTIVE, LEVEL_OK, Fault, fault_values
from scara_common.params import load_robot
from scara_common.records import Sensors
from scara_plant.plant import Plant
from scara_servo.driver import ServoDriver

ZERO = (0, 0, 0, 0)
VOLTS = [2.0, -2.0, 1.0, 1.0]


def _off(sched) -> bool:
    return {s for row in sched.states for s in row} == {0}


def _driven_from_the_next_speed_sample(drv: ServoDriver, k: int, counts: tuple[int, ...] = ZERO) -> None:
    """The loops restart from zero: I_d comes with the next speed sample (k % 5 == 0)."""
    while True:
        sched = drv.step(k, Sensors(k, counts, ZERO), VOLTS)
        if k % 5 == 0:
            assert not _off(sched), k
            return
        k += 1


def test_inactive_is_not_a_fault():
    v = fault_values([], Fault(10, "servo", None, INACTIVE))
    assert v["state"] == "inactive" and int(v["level"]) == LEVEL_OK and v["faults"] == "0"
    assert fault_values([], Fault(10, "axis", "A", "following_error"))["state"] == "disabled"


def test_servo_inhibit_switches_the_pwm_off_and_release_on_keeping_the_state():
    drv = ServoDriver(load_robot())
    assert not _off(drv.step(0, Sensors(0, ZERO, ZERO), VOLTS))
    drv.inhibit()
    assert drv.status()["state"] == "inactive" and not drv.tripped
    for k in range(1, 6):
        assert _off(drv.step(k, Sensors(k, (3 * k, 0, 0, 0), ZERO), None))
    assert drv.status()["tick"] == "5"                    # it ran on: the ticks and the counts are kept
    drv.release()
    assert drv.status()["state"] == "ok"
    _driven_from_the_next_speed_sample(drv, 6, (18, 0, 0, 0))


def test_servo_overcurrent_trip_is_cleared_once_the_current_is_back():
    params = load_robot()
    drv = ServoDriver(params)
    code = int(params.protection.overcurrent_A[0] / params.drive.current_adc_full_scale_A[0] * 2048) + 8
    assert _off(drv.step(0, Sensors(0, ZERO, (code, 0, 0, 0)), VOLTS))
    assert drv.tripped and drv.faults[0].kind == "overcurrent"
    assert "overcurrent limit on axis A" in drv.trip_cause()      # the cause is still there
    assert _off(drv.step(1, Sensors(1, ZERO, ZERO), VOLTS))       # latched
    assert drv.trip_cause() is None
    cleared = drv.clear_trip()
    assert [f.kind for f in cleared] == ["overcurrent"] and not drv.tripped and drv.status()["state"] == "ok"
    _driven_from_the_next_speed_sample(drv, 2)                    # the run goes on, the bridges driven


def test_plant_inhibit_release_and_clear_trip():
    plant = Plant(load_robot())
    off = lambda: int(plant.kstate[0]["off"])  # noqa: E731
    plant.inhibit()
    assert off() == 1 and plant.status()["state"] == "inactive" and not plant.tripped
    plant.release()
    assert off() == 0 and plant.status()["state"] == "ok"
    plant.trip(Fault(3, "plant", None, "watchdog"))
    plant.inhibit()                                       # tripped already: nothing more to switch off
    plant.release()
    assert off() == 1 and plant.tripped                   # a trip outlives a deactivation
    assert [f.kind for f in plant.clear_trip()] == ["watchdog"]
    assert off() == 0 and not plant.tripped and plant.status()["state"] == "ok"
    plant.inhibit()
    plant.trip(Fault(5, "plant", None, "watchdog"))
    plant.clear_trip()
    assert off() == 1                                     # cleared, but inactive: the bridges stay off
    plant.release()
    assert off() == 0
