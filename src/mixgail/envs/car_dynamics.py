"""Racing-car physics for ``mixgail/Racing-v0``: a dynamic bicycle model on arrays of cars.

The model, per car (SI units, car frame: x forward, y left, yaw counter-clockwise):

- **Body**: planar rigid body with longitudinal/lateral velocity ``vx, vy`` and yaw rate ``r``
  (dynamic bicycle model: one front and one rear axle).
- **Tyres**: per axle, a Pacejka-like lateral curve ``Fy = -D sin(C atan(B alpha))`` with the
  peak ``D = mu Fz``; past the peak slip angle the force *drops* (to ``sin(C pi/2)`` of the
  peak), which is what makes a car that enters a corner too fast slide or spin. Longitudinal
  and lateral forces share one friction circle ``Fx^2 + Fy^2 <= D^2``.
- **Wheel spin and lock-up**: an axle rolls (``omega = v / R`` plus a small display slip) while
  the friction circle can deliver the demanded drive/brake force; when the demand exceeds what
  is left after the lateral force, the axle switches to *sliding*: its force falls from the
  peak towards ``slide_ratio`` of it as the slip ratio grows (over ``slip_decay``), projected
  with the lateral force on the circle, and its spin rate becomes a state driven by the torque
  balance ``I domega/dt = T_drive - T_brake - Fx R``. It grips again once the slip ratio is
  back under ``peak_slip_ratio``. So too much throttle spins the (driven) rear wheels and too
  much brake locks the wheels, both of which cost lateral grip.
- **Balance**: the rear tyres have ``rear_grip`` times the front friction, so at the limit
  the car understeers (runs wide) unless load transfer (braking or lifting mid-corner) or
  power at the rear tips it into oversteer.
- **Loads**: static weight plus aerodynamic downforce, with longitudinal load transfer from the
  previous sub-step's acceleration (``m a_x h / L``).
- **Powertrain**: rear-wheel drive; an engine torque curve (uniform rpm table) with a rev
  limiter and engine braking, a slipping clutch below the launch rpm, and an automatic gearbox
  (up-shift above ``upshift_rpm``, down-shift below ``downshift_rpm``, at most one shift per
  ``shift_time``).
- **Resistances**: aerodynamic drag ``drag * |v| v`` and rolling resistance ``rolling * Fz``.
- **Steering**: the command in [-1, 1] (+1 = full left) sets a target wheel angle
  ``steer * max_steer`` that the actuator follows at ``steer_rate`` rad/s.

Integration: fixed sub-steps (``dt_control / substeps``) of semi-implicit Euler (velocities
first, then the pose with the new velocities). Slip angles divide by ``max(|v_lon|, v_min)``
and the lateral/yaw state is blended towards the kinematic bicycle model (rear axle without
slip) below ``kinematic_speed_high``, so the stiff low-speed tyre dynamics never destabilise
the explicit step and a car at walking pace turns with radius ``L / tan(delta)``.

Everything works on a ``(B, NSTATE)`` float64 state array, updated in place by numba kernels
(no Python loop over cars). :class:`CarParams` holds the constants and packs them into the
flat arrays the kernels read.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numba import njit

from mixgail.errors import MixgailError

# --- state columns of the (B, NSTATE) float64 car state --------------------------------------
X, Y, YAW, VX, VY, YAW_RATE, OMEGA_F, OMEGA_R, STEER, GEAR, RPM, AX, SLIDE_F, SLIDE_R, SHIFT_T = (
    range(15)
)
NSTATE = 15
"""Columns: world position ``x, y`` (m), ``yaw`` (rad), body velocities ``vx, vy`` (m/s),
``yaw_rate`` (rad/s), axle spin rates ``omega_f, omega_r`` (rad/s), actual wheel angle
``steer`` (rad), ``gear`` (1..n, stored as float), engine ``rpm``, longitudinal acceleration
``ax`` of the last sub-step (m/s^2, for load transfer), axle sliding flags ``slide_f, slide_r``
(0 rolling, +1 spinning faster than the ground, -1 locked/slower), ``shift_t`` (s since the last
gear change)."""

GRAVITY = 9.81
_RADS_TO_RPM = 60.0 / (2.0 * math.pi)

# --- indices into the packed parameter vector -----------------------------------------------
(
    P_MASS, P_IZ, P_A, P_B, P_H, P_HALF_TRACK, P_R, P_IW, P_MU, P_TB, P_TC, P_SLIDE, P_KAPPA,
    P_DRAG, P_DOWN, P_ROLL, P_MAX_STEER, P_STEER_RATE, P_BRAKE_T, P_BRAKE_FRONT, P_IE, P_EFF,
    P_IDLE, P_LAUNCH, P_LIMITER, P_UP, P_DOWNSHIFT, P_SHIFT_TIME, P_FRIC0, P_FRIC1, P_FINAL,
    P_RPM_STEP, P_VMIN, P_KIN_LO, P_KIN_HI, P_SLIP_DECAY, P_REAR_GRIP,
) = range(37)
_NPARAMS = 37


@dataclass(frozen=True)
class CarParams:
    """Physical constants of the racing car (defaults: a ~370 hp, 1150 kg rear-drive car with
    TORCS's 0.366 rad steer lock; 0-100 km/h in 3.8 s, top speed about 294 km/h)."""

    mass: float = 1150.0
    """Mass including the driver (kg)."""
    yaw_inertia: float = 1800.0
    """Moment of inertia about the vertical axis (kg m^2)."""
    cg_to_front: float = 1.25
    """Distance from the centre of gravity to the front axle (m)."""
    cg_to_rear: float = 1.35
    """Distance from the centre of gravity to the rear axle (m)."""
    cg_height: float = 0.30
    """Height of the centre of gravity, for longitudinal load transfer (m)."""
    half_track: float = 0.80
    """Half the distance between left and right wheels (m); only splits the wheel spin rates."""
    wheel_radius: float = 0.33
    """Tyre rolling radius (m)."""
    wheel_inertia: float = 1.0
    """Spin inertia of one wheel (kg m^2)."""
    mu: float = 1.3
    """Peak tyre friction coefficient (front tyres)."""
    rear_grip: float = 1.1
    """Rear tyre friction relative to the front: wider rear tyres make the car understeer at
    the limit (it runs wide rather than spinning) unless the driver upsets it."""
    tyre_b: float = 16.0
    """Pacejka stiffness factor B (1/rad): peak lateral force near 7.5 degrees of slip."""
    tyre_c: float = 1.4
    """Pacejka shape factor C: the fully sliding lateral force is sin(C pi/2) = 0.81 of the peak."""
    slide_ratio: float = 0.8
    """Longitudinal force of a spinning or locked axle, as a fraction of the peak."""
    peak_slip_ratio: float = 0.1
    """Slip ratio at the longitudinal grip limit."""
    slip_decay: float = 0.5
    """Slip-ratio scale over which a sliding tyre's force falls from the peak to the sliding force."""
    drag: float = 0.45
    """Aerodynamic drag 0.5 rho Cd A (N per (m/s)^2)."""
    downforce: float = 0.5
    """Aerodynamic downforce 0.5 rho Cl A (N per (m/s)^2), split like the static weight."""
    rolling: float = 0.015
    """Rolling resistance coefficient (fraction of the vertical load)."""
    max_steer: float = 0.366
    """Wheel angle at full steering command (rad; TORCS's default steer lock)."""
    steer_rate: float = 3.0
    """Steering actuator speed (rad/s of wheel angle)."""
    brake_torque: float = 4500.0
    """Total brake torque at full brake (N m)."""
    brake_front: float = 0.7
    """Fraction of the brake torque on the front axle."""
    engine_inertia: float = 0.15
    """Engine and flywheel inertia (kg m^2), reflected to the rear axle through the gearing."""
    drivetrain_efficiency: float = 0.9
    """Fraction of the engine torque that reaches the wheels."""
    idle_rpm: float = 1000.0
    """Engine idle speed (rpm)."""
    launch_rpm: float = 3000.0
    """Engine speed held by the slipping clutch at full throttle from rest (rpm)."""
    limiter_rpm: float = 7800.0
    """Rev limiter: no drive torque at or above this engine speed (rpm)."""
    upshift_rpm: float = 7200.0
    """Automatic gearbox: shift up above this engine speed (rpm)."""
    downshift_rpm: float = 3500.0
    """Automatic gearbox: shift down below this engine speed (rpm)."""
    shift_time: float = 0.25
    """Minimum time between two gear changes (s)."""
    engine_friction: float = 15.0
    """Engine braking torque at zero rpm with the throttle closed (N m)."""
    engine_friction_per_rpm: float = 0.004
    """Engine braking torque growth with rpm (N m per rpm)."""
    final_drive: float = 3.4
    """Final drive ratio."""
    gear_ratios: tuple[float, ...] = (3.1, 2.2, 1.7, 1.35, 1.1, 0.92)
    """Gearbox ratios, first to top gear."""
    torque_curve: tuple[float, ...] = (
        250.0, 270.0, 290.0, 305.0, 320.0, 335.0, 350.0, 365.0, 380.0,
        395.0, 405.0, 412.0, 415.0, 410.0, 400.0, 385.0, 360.0,
    )
    """Full-throttle engine torque (N m) at 0, 500, ..., 8000 rpm (uniform table)."""
    torque_curve_rpm_step: float = 500.0
    """Rpm spacing of ``torque_curve``."""
    length: float = 4.5
    """Body length (m), for the wall-contact footprint."""
    width: float = 1.9
    """Body width (m), for the wall-contact footprint."""
    min_slip_speed: float = 1.0
    """Lower bound of the speed that divides slip angles (m/s): low-speed handling."""
    kinematic_speed_low: float = 1.0
    """Below this speed (m/s) the lateral/yaw motion is purely kinematic."""
    kinematic_speed_high: float = 3.0
    """Above this speed (m/s) the lateral/yaw motion is purely dynamic (linear blend between)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            for v in values:
                if not math.isfinite(v):
                    raise MixgailError(f"CarParams.{f.name} must be finite, got {value!r}")
        positive = (
            "mass", "yaw_inertia", "cg_to_front", "cg_to_rear", "half_track", "wheel_radius",
            "wheel_inertia", "mu", "rear_grip", "tyre_b", "tyre_c", "max_steer", "steer_rate", "idle_rpm",
            "limiter_rpm", "upshift_rpm", "downshift_rpm", "final_drive", "torque_curve_rpm_step",
            "length", "width", "min_slip_speed", "slip_decay", "drivetrain_efficiency", "kinematic_speed_high",
        )
        for name in positive:
            if getattr(self, name) <= 0:
                raise MixgailError(f"CarParams.{name} must be > 0, got {getattr(self, name)}")
        nonneg = ("cg_height", "drag", "downforce", "rolling", "brake_torque", "engine_inertia",
                  "shift_time", "engine_friction", "engine_friction_per_rpm", "peak_slip_ratio",
                  "kinematic_speed_low", "launch_rpm")
        for name in nonneg:
            if getattr(self, name) < 0:
                raise MixgailError(f"CarParams.{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.brake_front <= 1.0:
            raise MixgailError(f"CarParams.brake_front must be in [0, 1], got {self.brake_front}")
        if not 0.0 < self.slide_ratio <= 1.0:
            raise MixgailError(f"CarParams.slide_ratio must be in (0, 1], got {self.slide_ratio}")
        if not 1.0 < self.tyre_c < 2.0:
            raise MixgailError(f"CarParams.tyre_c must be in (1, 2), got {self.tyre_c}")
        if not self.gear_ratios or any(g <= 0 for g in self.gear_ratios):
            raise MixgailError("CarParams.gear_ratios must be a non-empty tuple of positive ratios")
        if any(b >= a for a, b in zip(self.gear_ratios, self.gear_ratios[1:])):
            raise MixgailError("CarParams.gear_ratios must decrease from first to top gear")
        if len(self.torque_curve) < 2 or any(t < 0 for t in self.torque_curve):
            raise MixgailError("CarParams.torque_curve needs >= 2 non-negative torques")
        if not self.downshift_rpm < self.upshift_rpm < self.limiter_rpm:
            raise MixgailError("CarParams needs downshift_rpm < upshift_rpm < limiter_rpm")
        if self.kinematic_speed_low >= self.kinematic_speed_high:
            raise MixgailError("CarParams needs kinematic_speed_low < kinematic_speed_high")

    @property
    def wheelbase(self) -> float:
        """Front-to-rear axle distance ``L = a + b`` (m)."""
        return self.cg_to_front + self.cg_to_rear

    def pack(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The arrays the numba kernels read: ``(params (37,), gear_ratios (G,), torque (T,))``,
        all float64."""
        p = np.zeros(_NPARAMS, dtype=np.float64)
        p[P_MASS], p[P_IZ] = self.mass, self.yaw_inertia
        p[P_A], p[P_B], p[P_H] = self.cg_to_front, self.cg_to_rear, self.cg_height
        p[P_HALF_TRACK], p[P_R], p[P_IW] = self.half_track, self.wheel_radius, self.wheel_inertia
        p[P_MU], p[P_TB], p[P_TC] = self.mu, self.tyre_b, self.tyre_c
        p[P_SLIDE], p[P_KAPPA] = self.slide_ratio, self.peak_slip_ratio
        p[P_SLIP_DECAY], p[P_REAR_GRIP] = self.slip_decay, self.rear_grip
        p[P_DRAG], p[P_DOWN], p[P_ROLL] = self.drag, self.downforce, self.rolling
        p[P_MAX_STEER], p[P_STEER_RATE] = self.max_steer, self.steer_rate
        p[P_BRAKE_T], p[P_BRAKE_FRONT] = self.brake_torque, self.brake_front
        p[P_IE], p[P_EFF] = self.engine_inertia, self.drivetrain_efficiency
        p[P_IDLE], p[P_LAUNCH], p[P_LIMITER] = self.idle_rpm, self.launch_rpm, self.limiter_rpm
        p[P_UP], p[P_DOWNSHIFT], p[P_SHIFT_TIME] = (
            self.upshift_rpm, self.downshift_rpm, self.shift_time)
        p[P_FRIC0], p[P_FRIC1] = self.engine_friction, self.engine_friction_per_rpm
        p[P_FINAL], p[P_RPM_STEP] = self.final_drive, self.torque_curve_rpm_step
        p[P_VMIN], p[P_KIN_LO], p[P_KIN_HI] = (
            self.min_slip_speed, self.kinematic_speed_low, self.kinematic_speed_high)
        gears = np.asarray(self.gear_ratios, dtype=np.float64)
        torque = np.asarray(self.torque_curve, dtype=np.float64)
        return p, gears, torque


def init_state(
    num_cars: int, x: np.ndarray, y: np.ndarray, yaw: np.ndarray, speed: np.ndarray,
    params: CarParams,
) -> np.ndarray:
    """A ``(B, NSTATE)`` state: cars at ``x, y`` (m), heading ``yaw`` (rad), rolling straight
    ahead at ``speed`` (m/s, >= 0), in the gear the automatic gearbox would pick for it.

    Args:
        x, y, yaw, speed: ``(B,)`` arrays (or scalars broadcast to ``(B,)``).
    """
    st = np.zeros((num_cars, NSTATE), dtype=np.float64)
    st[:, X], st[:, Y], st[:, YAW] = x, y, yaw
    st[:, VX] = speed
    st[:, OMEGA_F] = st[:, VX] / params.wheel_radius
    st[:, OMEGA_R] = st[:, OMEGA_F]
    # Lowest gear whose engine speed is below the up-shift point.
    gears = np.asarray(params.gear_ratios)
    wheel_rpm = st[:, OMEGA_R, None] * gears[None, :] * params.final_drive * _RADS_TO_RPM
    ok = wheel_rpm < params.upshift_rpm
    st[:, GEAR] = np.where(ok.any(axis=1), ok.argmax(axis=1), len(gears) - 1) + 1
    ratio = gears[st[:, GEAR].astype(np.int64) - 1] * params.final_drive
    st[:, RPM] = np.maximum(st[:, OMEGA_R] * ratio * _RADS_TO_RPM, params.idle_rpm)
    st[:, SHIFT_T] = params.shift_time
    return st


@njit(cache=True, inline="always")
def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (min(v, hi))


@njit(cache=True, inline="always")
def _engine_torque(rpm: float, torque: np.ndarray, rpm_step: float) -> float:
    """Full-throttle torque (N m) at ``rpm`` by linear interpolation in the uniform table."""
    u = rpm / rpm_step
    if u <= 0.0:
        return torque[0]
    k = int(u)
    if k >= torque.shape[0] - 1:
        return torque[torque.shape[0] - 1]
    f = u - k
    return torque[k] * (1.0 - f) + torque[k + 1] * f


@njit(cache=True, inline="always")
def _axle_longitudinal(
    v: float, fy0: float, d: float, t_drive: float, t_brake: float, omega: float,
    slide: float, inertia: float, p: np.ndarray, dt: float,
) -> tuple[float, float, float, float]:
    """One axle's tyre forces and spin for one sub-step (see the module docstring).

    Args:
        v: wheel-frame longitudinal ground speed (m/s). fy0: pure-slip lateral force (N).
        d: peak force ``mu Fz`` (N). t_drive: drive torque (N m, + forward). t_brake: brake
        torque magnitude (N m). omega: spin rate (rad/s). slide: 0 rolling, +-1 sliding.
        inertia: spin inertia seen by the axle (kg m^2).
    Returns:
        ``(fx, fy, omega, slide)`` after the sub-step.
    """
    radius = p[P_R]
    kappa = p[P_KAPPA]
    if slide == 0.0:
        # Rolling: the tyre delivers the demanded force if the friction circle has room left
        # after the lateral force. The brake's direction is smoothed near standstill (it holds
        # a stopped car instead of pushing it backwards).
        f_dem = (t_drive - t_brake * _clip(v / 0.5, -1.0, 1.0)) / radius
        cap = math.sqrt(max(d * d - fy0 * fy0, 0.0))
        if abs(f_dem) <= cap:
            omega = (v + (f_dem / d) * kappa * max(abs(v), 1.0)) / radius
            return f_dem, fy0, omega, 0.0
        slide = 1.0 if f_dem > 0.0 else -1.0
        omega = (v + slide * kappa * max(abs(v), 1.0)) / radius
    # Sliding: past the peak slip ratio the force falls from the peak towards the sliding
    # force (slide_ratio of the peak) as the slip grows, projected with the lateral force on
    # the circle. The falling branch is what keeps a spinning wheel spinning while the torque
    # stays above the sliding force, and lets it grip again once the torque drops.
    v_ref = max(abs(v), p[P_VMIN])
    slip = abs(omega * radius - v) / v_ref
    excess = max(slip - kappa, 0.0)
    ratio = p[P_SLIDE] + (1.0 - p[P_SLIDE]) * math.exp(-excess / p[P_SLIP_DECAY])
    fx = slide * ratio * d
    fy = fy0
    norm = math.sqrt(fx * fx + fy * fy)
    if norm > d:
        fx *= d / norm
        fy *= d / norm
    omega += dt * (t_drive - fx * radius) / inertia
    # Brakes oppose the spin and hold a wheel that they can stop within the step (lock-up).
    dw = dt * t_brake / inertia
    if abs(omega) <= dw:
        omega = 0.0
    else:
        omega -= dw if omega > 0.0 else -dw
    # Grip again once the slip is back under the peak slip ratio (or changed sign).
    if slide * (omega * radius - v) <= kappa * v_ref:
        slide = 0.0
        omega = v / radius
    return fx, fy, omega, slide


@njit(cache=True)
def _substep(st: np.ndarray, i: int, steer_cmd: float, throttle: float, brake: float,
             p: np.ndarray, gears: np.ndarray, torque: np.ndarray, dt: float) -> None:
    """Advance car ``i`` of ``st`` (B, NSTATE) by one physics sub-step of ``dt`` seconds."""
    m, iz, a, b, h = p[P_MASS], p[P_IZ], p[P_A], p[P_B], p[P_H]
    wheelbase = a + b
    vx, vy, r = st[i, VX], st[i, VY], st[i, YAW_RATE]

    # Steering actuator: rate-limited towards the commanded wheel angle.
    delta = st[i, STEER]
    step = _clip(steer_cmd * p[P_MAX_STEER] - delta, -p[P_STEER_RATE] * dt, p[P_STEER_RATE] * dt)
    delta += step
    cd, sd = math.cos(delta), math.sin(delta)

    # Vertical loads: weight + downforce, static split plus longitudinal load transfer.
    speed2 = vx * vx + vy * vy
    speed = math.sqrt(speed2)
    weight = m * GRAVITY + p[P_DOWN] * speed2
    fz_f = weight * b / wheelbase - m * st[i, AX] * h / wheelbase
    fz_f = _clip(fz_f, 0.05 * weight, 0.95 * weight)
    fz_r = weight - fz_f
    d_f = p[P_MU] * fz_f
    d_r = p[P_MU] * p[P_REAR_GRIP] * fz_r

    # Slip angles from the wheel-frame velocities (valid forwards, backwards and sideways).
    vlon_f = vx * cd + (vy + a * r) * sd
    vlat_f = -vx * sd + (vy + a * r) * cd
    vlon_r = vx
    vlat_r = vy - b * r
    vmin = p[P_VMIN]
    alpha_f = math.atan2(vlat_f, max(abs(vlon_f), vmin))
    alpha_r = math.atan2(vlat_r, max(abs(vlon_r), vmin))
    tb, tc = p[P_TB], p[P_TC]
    fy0_f = -d_f * math.sin(tc * math.atan(tb * alpha_f))
    fy0_r = -d_r * math.sin(tc * math.atan(tb * alpha_r))

    # Powertrain: engine speed from the rear axle, slipping clutch below the launch rpm.
    gear = int(st[i, GEAR])
    ratio = gears[gear - 1] * p[P_FINAL]
    omega_r = st[i, OMEGA_R]
    rpm_w = abs(omega_r) * ratio * _RADS_TO_RPM
    rpm = max(rpm_w, p[P_IDLE] + throttle * (p[P_LAUNCH] - p[P_IDLE]))
    drive = 0.0 if rpm_w >= p[P_LIMITER] else throttle * _engine_torque(rpm, torque, p[P_RPM_STEP])
    # Engine braking with the throttle closed, only once the clutch is engaged.
    friction = ((p[P_FRIC0] + p[P_FRIC1] * rpm_w) * (1.0 - throttle)
                * _clip((rpm_w - p[P_IDLE]) / 500.0, 0.0, 1.0))
    if omega_r < 0.0:
        friction = -friction
    t_drive = (drive - friction) * ratio * p[P_EFF]
    t_brake_f = brake * p[P_BRAKE_T] * p[P_BRAKE_FRONT]
    t_brake_r = brake * p[P_BRAKE_T] * (1.0 - p[P_BRAKE_FRONT])
    inertia_f = 2.0 * p[P_IW]
    inertia_r = 2.0 * p[P_IW] + p[P_IE] * ratio * ratio

    fx_f, fy_f, omega_f, slide_f = _axle_longitudinal(
        vlon_f, fy0_f, d_f, 0.0, t_brake_f, st[i, OMEGA_F], st[i, SLIDE_F], inertia_f, p, dt)
    fx_r, fy_r, omega_r, slide_r = _axle_longitudinal(
        vlon_r, fy0_r, d_r, t_drive, t_brake_r, omega_r, st[i, SLIDE_R], inertia_r, p, dt)

    # Body forces in the car frame.
    ffx = fx_f * cd - fy_f * sd
    ffy = fx_f * sd + fy_f * cd
    f_x = ffx + fx_r - p[P_DRAG] * speed * vx - p[P_ROLL] * weight * _clip(vx / 0.5, -1.0, 1.0)
    f_y = ffy + fy_r - p[P_DRAG] * speed * vy
    m_z = a * ffy - b * fy_r

    # Semi-implicit Euler: velocities first ...
    ax = f_x / m
    vx_new = vx + dt * (ax + vy * r)
    vy_dyn = vy + dt * (f_y / m - vx * r)
    r_dyn = r + dt * m_z / iz
    # ... blended towards the kinematic bicycle at low speed (stiff tyre dynamics there).
    w = _clip((speed - p[P_KIN_LO]) / (p[P_KIN_HI] - p[P_KIN_LO]), 0.0, 1.0)
    r_kin = vx_new * math.tan(delta) / wheelbase
    vy_kin = b * r_kin
    vy_new = w * vy_dyn + (1.0 - w) * vy_kin
    r_new = w * r_dyn + (1.0 - w) * r_kin
    # ... then the pose with the new velocities.
    yaw = st[i, YAW] + dt * r_new
    cy, sy = math.cos(yaw), math.sin(yaw)
    st[i, X] += dt * (vx_new * cy - vy_new * sy)
    st[i, Y] += dt * (vx_new * sy + vy_new * cy)
    st[i, YAW] = yaw
    st[i, VX], st[i, VY], st[i, YAW_RATE] = vx_new, vy_new, r_new
    st[i, OMEGA_F], st[i, OMEGA_R] = omega_f, omega_r
    st[i, SLIDE_F], st[i, SLIDE_R] = slide_f, slide_r
    st[i, STEER] = delta
    st[i, AX] = ax

    # Automatic gearbox, at most one change per shift_time.
    shift_t = st[i, SHIFT_T] + dt
    rpm_w = abs(omega_r) * ratio * _RADS_TO_RPM
    n_gears = gears.shape[0]
    if shift_t >= p[P_SHIFT_TIME]:
        if rpm_w > p[P_UP] and gear < n_gears:
            gear += 1
            shift_t = 0.0
        elif (rpm_w < p[P_DOWNSHIFT] and gear > 1
              and rpm_w * gears[gear - 2] / gears[gear - 1] < p[P_UP]):
            gear -= 1
            shift_t = 0.0
    ratio = gears[gear - 1] * p[P_FINAL]
    rpm_w = abs(omega_r) * ratio * _RADS_TO_RPM
    st[i, GEAR] = gear
    st[i, SHIFT_T] = shift_t
    st[i, RPM] = max(rpm_w, p[P_IDLE] + throttle * (p[P_LAUNCH] - p[P_IDLE]))


@njit(cache=True)
def step_cars(st: np.ndarray, steer: np.ndarray, throttle: np.ndarray, brake: np.ndarray,
              p: np.ndarray, gears: np.ndarray, torque: np.ndarray, dt: float,
              substeps: int) -> None:
    """Advance every car by one control period ``dt`` (s) in ``substeps`` equal sub-steps,
    holding the controls; updates ``st`` (B, NSTATE) in place.

    Args:
        steer: ``(B,)`` in [-1, 1] (+1 = full left). throttle, brake: ``(B,)`` in [0, 1].
        p, gears, torque: :meth:`CarParams.pack`.
    """
    h = dt / substeps
    for i in range(st.shape[0]):
        for _ in range(substeps):
            _substep(st, i, steer[i], throttle[i], brake[i], p, gears, torque, h)


@njit(cache=True)
def wheel_spin_rates(st: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """Spin rates of the 4 wheels (rad/s) in TORCS order: front-right, front-left, rear-right,
    rear-left, into ``out`` (B, 4). The two wheels of an axle differ by the yaw rate times the
    track (the outer wheel of a turn rolls faster)."""
    k = p[P_HALF_TRACK] / p[P_R]
    for i in range(st.shape[0]):
        dw = st[i, YAW_RATE] * k
        out[i, 0] = st[i, OMEGA_F] + dw
        out[i, 1] = st[i, OMEGA_F] - dw
        out[i, 2] = st[i, OMEGA_R] + dw
        out[i, 3] = st[i, OMEGA_R] - dw
