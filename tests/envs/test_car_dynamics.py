"""Physics sanity of the Racing-v0 car (mixgail.envs.car_dynamics), on bare car states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mixgail.envs import car_dynamics as cd
from mixgail.errors import MixgailError

CAR = cd.CarParams()
P, GEARS, TORQUE = CAR.pack()
DT, SUB = 0.05, 10


def drive(st: np.ndarray, steer: float, throttle: float, brake: float, seconds: float,
          record: int | None = None) -> list[np.ndarray]:
    """Hold the controls for ``seconds``; returns the state after each step if asked."""
    b = st.shape[0]
    out = []
    for _ in range(round(seconds / DT)):
        cd.step_cars(st, np.full(b, steer), np.full(b, throttle), np.full(b, brake), P, GEARS,
                     TORQUE, DT, SUB)
        if record is not None:
            out.append(st[record].copy())
    return out


def car_at(speed_kmh: float) -> np.ndarray:
    return cd.init_state(1, 0.0, 0.0, 0.0, speed_kmh / 3.6, CAR)


def test_full_throttle_accelerates_shifts_and_tops_out():
    st = car_at(0.0)
    trace = np.array(drive(st, 0.0, 1.0, 0.0, 70.0, record=0))
    kmh = trace[:, cd.VX] * 3.6
    gears = trace[:, cd.GEAR]
    # Accelerates: 0-100 km/h in a sports car's time, and keeps gaining speed.
    t100 = np.argmax(kmh >= 100.0) * DT
    assert 3.0 < t100 < 8.0, t100
    assert np.all(np.diff(kmh) > -1e-6)
    # Shifts up through every gear in order, never down, never skipping one.
    changes = np.diff(gears)
    assert set(np.unique(changes)) <= {0.0, 1.0}
    assert gears[-1] == len(CAR.gear_ratios)
    # A plausible top speed, where drag balances the power (it has stopped gaining).
    assert 200.0 <= kmh[-1] <= 320.0, kmh[-1]
    assert kmh[-1] - kmh[-20] < 1.0
    # The revs stay below the limiter and the car goes straight.
    assert trace[:, cd.RPM].max() <= CAR.limiter_rpm + 200.0
    assert np.abs(trace[:, cd.Y]).max() < 1e-6 and np.abs(trace[:, cd.YAW_RATE]).max() < 1e-9


def test_standing_start_spins_the_driven_wheels():
    st = car_at(0.0)
    trace = np.array(drive(st, 0.0, 1.0, 0.0, 1.0, record=0))
    r = CAR.wheel_radius
    # Rear-wheel drive at the traction limit: the rear wheels turn faster than the ground
    # (slip ratio above the 10% of peak grip, the axle flagged as spinning), the front ones
    # roll with the ground.
    assert np.any(trace[5:, cd.OMEGA_R] * r > trace[5:, cd.VX] * 1.08)
    assert np.any(trace[:, cd.SLIDE_R] > 0)
    np.testing.assert_allclose(trace[:, cd.OMEGA_F] * r, trace[:, cd.VX], rtol=0.02, atol=0.05)


def test_braking_from_200_kmh_stops_in_a_plausible_distance():
    st = car_at(200.0)
    trace = np.array(drive(st, 0.0, 0.0, 1.0, 10.0, record=0))
    stopped = np.argmax(trace[:, cd.VX] < 0.05)
    assert stopped > 0
    distance = trace[stopped, cd.X]
    # mu ~ 1.3 with downforce: about 1.1-1.3 g on average, i.e. 110-150 m (a road car: ~160 m).
    assert 80.0 < distance < 180.0, distance
    # It stays stopped (the brake holds it) and straight.
    assert np.abs(trace[stopped:, cd.VX]).max() < 0.1
    assert abs(trace[-1, cd.Y]) < 1e-6


def test_a_front_biased_brake_locks_the_front_wheels():
    car = cd.CarParams(brake_front=1.0, brake_torque=8000.0)
    p, g, t = car.pack()
    st = cd.init_state(1, 0.0, 0.0, 0.0, 100 / 3.6, car)
    cd.step_cars(st, np.zeros(1), np.zeros(1), np.ones(1), p, g, t, DT, SUB)
    assert st[0, cd.SLIDE_F] == -1.0 and st[0, cd.OMEGA_F] == 0.0
    assert st[0, cd.OMEGA_R] * car.wheel_radius == pytest.approx(st[0, cd.VX], rel=0.02)


def test_hard_steering_at_speed_saturates_the_tyres_and_slides():
    st = car_at(150.0)
    v0 = st[0, cd.VX]
    trace = np.array(drive(st, 1.0, 0.3, 0.0, 1.5, record=0))
    vy = trace[:, cd.VY]
    r = trace[:, cd.YAW_RATE]
    # The car slides: the lateral velocity grows to several m/s (sideways).
    assert np.all(np.diff(np.abs(vy[:16])) > 0)
    assert np.abs(vy).max() > 5.0
    # The yaw rate is limited by grip, far below the kinematic v tan(delta) / L.
    kinematic = v0 * math.tan(CAR.max_steer) / CAR.wheelbase
    assert np.abs(r).max() < 0.3 * kinematic
    # The lateral acceleration never exceeds what the tyres can give (mu g plus downforce).
    ay = np.gradient(vy, DT) + trace[:, cd.VX] * r
    mu_max = CAR.mu * CAR.rear_grip * (1 + CAR.downforce * v0**2 / (CAR.mass * cd.GRAVITY))
    assert np.abs(ay).max() < 1.05 * mu_max * cd.GRAVITY


def test_too_fast_with_power_in_a_corner_slides_sideways():
    st = car_at(150.0)
    trace = np.array(drive(st, 0.4, 1.0, 0.0, 3.0, record=0))
    beta = np.degrees(np.arctan2(trace[:, cd.VY], trace[:, cd.VX]))
    assert np.abs(beta).max() > 30.0  # the body slip angle of a car out of control
    # The same corner taken gently stays under control.
    st = car_at(80.0)
    trace = np.array(drive(st, 0.1, 0.2, 0.0, 3.0, record=0))
    assert np.abs(np.degrees(np.arctan2(trace[:, cd.VY], trace[:, cd.VX]))).max() < 3.0


def test_gentle_corner_matches_the_steady_state_bicycle():
    # 80 km/h, small steer: linear tyres, a slightly understeering car.
    st = car_at(80.0)
    trace = np.array(drive(st, 0.05, 0.25, 0.0, 4.0, record=0))
    v, r = trace[-1, cd.VX], trace[-1, cd.YAW_RATE]
    delta = 0.05 * CAR.max_steer
    kinematic = v * math.tan(delta) / CAR.wheelbase
    assert 0.7 * kinematic < r < kinematic  # understeer: a little less than kinematic
    assert abs(trace[-1, cd.YAW_RATE] - trace[-10, cd.YAW_RATE]) < 0.01  # steady


@pytest.mark.parametrize("speed_kmh", [2.0, 7.0])
def test_low_speed_is_kinematic_steering(speed_kmh: float):
    st = car_at(speed_kmh)
    trace = np.array(drive(st, 0.6, 0.0, 0.0, 0.5, record=0))
    s = trace[-1]
    delta = s[cd.STEER]
    assert delta == pytest.approx(0.6 * CAR.max_steer)
    # Rear axle without slip: yaw rate v tan(delta) / L and lateral velocity b * r.
    assert s[cd.YAW_RATE] == pytest.approx(s[cd.VX] * math.tan(delta) / CAR.wheelbase, rel=0.03)
    assert s[cd.VY] == pytest.approx(CAR.cg_to_rear * s[cd.YAW_RATE], rel=0.05, abs=1e-3)


def test_steering_is_rate_limited():
    st = car_at(50.0)
    drive(st, 1.0, 0.0, 0.0, DT)
    assert st[0, cd.STEER] == pytest.approx(CAR.steer_rate * DT)


def test_stable_and_finite_for_random_controls_at_all_speeds():
    rng = np.random.default_rng(0)
    b = 300
    st = cd.init_state(b, 0.0, 0.0, rng.uniform(-np.pi, np.pi, b), rng.uniform(0, 300, b) / 3.6,
                       CAR)
    top = 0.0
    for k in range(600):
        if k % 10 == 0:
            steer, thr = rng.uniform(-1, 1, b), rng.uniform(0, 1, b)
            brk = rng.uniform(0, 1, b) * (rng.uniform(size=b) < 0.3)
        cd.step_cars(st, steer, thr, brk, P, GEARS, TORQUE, DT, SUB)
        assert np.isfinite(st).all()
        top = max(top, float(np.hypot(st[:, cd.VX], st[:, cd.VY]).max()) * 3.6)
    assert top < 330.0
    assert np.abs(st[:, cd.YAW_RATE]).max() < 10.0
    assert st[:, cd.GEAR].min() >= 1 and st[:, cd.GEAR].max() <= len(CAR.gear_ratios)


def test_init_state_picks_the_gear_and_wheel_speeds():
    st = cd.init_state(3, 0.0, 0.0, 0.0, np.array([0.0, 100.0, 250.0]) / 3.6, CAR)
    assert st[:, cd.GEAR].tolist() == [1, 2, 6]
    np.testing.assert_allclose(st[:, cd.OMEGA_F] * CAR.wheel_radius, st[:, cd.VX])
    assert st[0, cd.RPM] == CAR.idle_rpm
    assert (st[:, cd.RPM] < CAR.upshift_rpm).all()


def test_wheel_spin_rates_split_by_yaw_rate():
    st = car_at(72.0)
    st[0, cd.YAW_RATE] = 0.5
    out = np.zeros((1, 4))
    cd.wheel_spin_rates(st, P, out)
    w = 20.0 / CAR.wheel_radius
    dw = 0.5 * CAR.half_track / CAR.wheel_radius
    # TORCS order FR, FL, RR, RL: turning left, the right wheels are outside and faster.
    np.testing.assert_allclose(out[0], [w + dw, w - dw, w + dw, w - dw])


@pytest.mark.parametrize("kwargs", [
    {"mass": -1.0}, {"mu": 0.0}, {"brake_front": 1.5}, {"gear_ratios": (2.0, 3.0)},
    {"gear_ratios": ()}, {"drag": float("nan")}, {"upshift_rpm": 9000.0}, {"tyre_c": 2.5},
    {"kinematic_speed_low": 5.0},
])
def test_invalid_car_params_raise(kwargs):
    with pytest.raises(MixgailError):
        cd.CarParams(**kwargs)
