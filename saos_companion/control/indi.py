"""The SAOS INDI outer loop (paper §III; docs/controller.md): one class for one aircraft or a batch.

Per step, at the configured rate:
1. position error -> speed setpoint -> acceleration setpoint, per NED axis, with bounds;
2. the measured NED acceleration, attitude (ZXY), thrust state, AoA and airspeed through the same
   Butterworth low-pass;
3. v = a_sp - a_filt; G = G_T + G_L + G_D at the filtered state, lift and drag from the AoA polar
   (AOS-E) or from pitch (BASE);
4. bounded WLS over du = [roll, pitch, thrust] with the bank, pitch, AoA pitch and thrust bounds;
5. if switching is on and the full solution pins thrust at zero, the reduced 2x2 problem (yz or xy)
   with thrust held at zero;
6. command = filtered state + du, as ZXY angles, a MAVLink quaternion and a normalised throttle.

``SaosController(cfg)`` runs one aircraft on Python floats; ``SaosController(cfg, batch_size=N)``
runs N aircraft on (N,) arrays with the same code (``backend``). Presets can differ per aircraft
in a batch (the sweep flies all six side by side) and change at any step (in-flight switching).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..config import AircraftConfig
from .aero import aero_model
from .allocation import solve_wls
from .backend import NUMPY, SCALAR
from .effectiveness import effectiveness, reduced_rows, rotate_rows_to_heading
from .filters import LowPassBank, StackedLowPassBank, butterworth_lowpass
from .frames import quat_from_zxy, zxy_from_quat
from .presets import FeatureFlags, preset_flags

Vec3 = Sequence[Any]

MODE_FULL, MODE_REDUCED_YZ, MODE_REDUCED_XY = 0, 1, 2
QUATERNION_NORM_TOL = 0.02   # |q|^2 further than this from 1 is not an attitude: the step is invalid
MODE_NAMES = {MODE_FULL: "full", MODE_REDUCED_YZ: "reduced-yz", MODE_REDUCED_XY: "reduced-xy"}


@dataclass
class ControllerInput:
    """One step of measurements; each entry a float (one aircraft) or an (N,) array (batch)."""

    position_ned_m: Vec3
    velocity_ned_mps: Vec3
    accel_ned_mps2: Vec3      # kinematic acceleration (gravity removed): ~0 in steady flight
    attitude_q: Sequence[Any]  # (w, x, y, z), body orientation in NED
    airspeed_mps: Any
    aoa_rad: Any
    aoa_valid: Any = True      # False when the vane has no reading (the runtime decides)


@dataclass
class Reference:
    """Where to hover and which way to face (into the wind)."""

    position_ned_m: Vec3
    heading_rad: Any = 0.0


@dataclass
class StepRecord:
    """Controller internals of one step, for logging and analysis."""

    position_error_m: list[Any]
    speed_sp_mps: list[Any]
    accel_sp_mps2: list[Any]
    accel_filt_mps2: list[Any]
    v_mps2: list[Any]             # acceleration increment demanded, in the allocation frame
    G: list[list[Any]]            # full effectiveness, in the allocation frame
    du: list[Any]                 # applied increment: roll [rad], pitch [rad], thrust [m/s^2]
    du_full: list[Any]            # the full problem's solution
    du_lo: list[Any]              # bounds of the full problem
    du_hi: list[Any]
    thrust_in_g_mps2: Any         # the thrust magnitude G_T was evaluated with
    mode: Any                     # MODE_FULL / MODE_REDUCED_YZ / MODE_REDUCED_XY
    thrust_pinned: Any            # full solution had thrust at its lower bound
    aoa_limit_active: Any         # the AoA pitch limit was the tighter upper pitch bound
    roll_filt_rad: Any
    pitch_filt_rad: Any
    thrust_filt_mps2: Any
    aoa_used_rad: Any
    airspeed_used_mps: Any
    lift_mps2: Any
    lift_slope_mps2: Any
    drag_slope_mps2: Any
    wls_iterations: int
    wls_converged: Any


@dataclass
class ControllerOutput:
    """The setpoint to send (SET_ATTITUDE_TARGET type_mask 7) and what led to it."""

    roll_rad: Any                 # ZXY Euler angles of the commanded attitude
    pitch_rad: Any
    yaw_rad: Any
    throttle: Any                 # normalised 0..1
    q: tuple[Any, Any, Any, Any]  # (w, x, y, z), body orientation in NED
    valid: Any                    # False: inputs or result not finite; do not send
    record: StepRecord


def _flag_value(flag: bool, mask: Any, current: Any, batch: bool) -> Any:
    if not batch:
        return flag
    return np.where(mask, flag, current)


class SaosController:
    """The outer loop with its filter and motor-model state."""

    def __init__(self, config: AircraftConfig, batch_size: int | None = None,
                 preset: str | None = None, base_dir: Any = None):
        self.config = config
        self.p = config.controller
        self.batch = batch_size is not None
        self.n = batch_size if self.batch else 1
        self.xp = NUMPY if self.batch else SCALAR
        self.aero = aero_model(config.aero, base_dir)
        self.dt = self.p.period_s
        self.filter_coeffs = butterworth_lowpass(self.p.filter_cutoff_hz, self.p.rate_hz)
        self.motor_alpha = 1.0 - math.exp(-config.airframe.motor_bandwidth_radps * self.dt)
        res = self.p.research
        mass = 1.0 if res.anchor_unit_mass else config.airframe.mass_kg
        self.q_over_m = config.airframe.dynamic_pressure_coefficient / mass
        self.thrust_max = config.airframe.thrust_max_specific_mps2
        self.flags: dict[str, Any] = {}
        self.use_xy: Any = self._full(self.p.switching.reduced_axes == "xy")   # the configured variant
        self.set_preset(preset or self.p.preset)
        self.position_gain: list[Any] = [self._full(k) for k in self.p.position_gain_per_s]
        self.speed_gain: list[Any] = [self._full(k) for k in self.p.speed_gain_per_s]
        self.bank: LowPassBank | None = None
        self.motor: Any = self._full(0.0)
        self.reduced_prev: Any = self._full(False)
        self.reduced_time_s: Any = self._full(0.0)
        self.last_filtered: list[Any] = []
        self.initialized: Any = self._full(False)
        self.status_full: list[Any] | None = None      # warm start of the active sets
        self.status_reduced: list[Any] | None = None

    # --- configuration in flight -------------------------------------------------------------

    def _full(self, value: Any) -> Any:
        if not self.batch:
            return value
        return np.full(self.n, value)

    def set_preset(self, name: str, rows: Any = None) -> None:
        """Switch to a preset (all rows, or the rows selected by a boolean mask/index)."""
        self.set_flags(preset_flags(name), rows)

    def set_flags(self, flags: FeatureFlags, rows: Any = None) -> None:
        mask = True
        if self.batch and rows is not None:
            mask = np.zeros(self.n, dtype=bool)
            mask[rows] = True
        for key in ("aoa_limit", "drag_term", "aoa_effectiveness", "switching", "height_float"):
            current = self.flags.get(key, self._full(False))
            self.flags[key] = _flag_value(getattr(flags, key), mask, current, self.batch)
        # a preset with its own reduced variant overrides the configured one while it flies
        for key, value in (("axes_fixed", bool(flags.reduced_axes)), ("axes_fixed_xy", flags.reduced_axes == "xy")):
            current = self.flags.get(key, self._full(False))
            self.flags[key] = _flag_value(value, mask, current, self.batch)

    def set_gains(self, position_per_s: Sequence[Any] | None = None, speed_per_s: Sequence[Any] | None = None,
                  rows: Any = None) -> None:
        """Per-axis (north, east, down) position and speed gains for all rows or the selected ones — the
        configured gains are the default; a gain study flies several gain sets in one batch."""
        mask = True
        if self.batch and rows is not None:
            mask = np.zeros(self.n, dtype=bool)
            mask[rows] = True
        for target, values in ((self.position_gain, position_per_s), (self.speed_gain, speed_per_s)):
            if values is None:
                continue
            if len(values) != 3:
                raise ValueError("gains need one value per NED axis")
            for i, v in enumerate(values):
                target[i] = np.where(mask, v, target[i]) if self.batch else float(v)

    def feature_flags(self) -> FeatureFlags:
        """One aircraft's flags in force, as the preset table writes them."""
        if self.batch:
            raise ValueError("feature_flags() is for one aircraft; a batch has them per row")
        fl = self.flags
        axes = ("xy" if fl["axes_fixed_xy"] else "yz") if fl["axes_fixed"] else ""
        return FeatureFlags(bool(fl["aoa_limit"]), bool(fl["drag_term"]), bool(fl["aoa_effectiveness"]),
                            bool(fl["switching"]), axes, bool(fl["height_float"]))

    def set_reduced_axes(self, axes: str | Sequence[str]) -> None:
        """'yz' or 'xy' for all rows, or one entry per row of a batch."""
        if isinstance(axes, str):
            if axes not in ("yz", "xy"):
                raise ValueError(f"reduced axes must be 'yz' or 'xy', got {axes!r}")
            self.use_xy = self._full(axes == "xy")
        else:
            if not self.batch or len(axes) != self.n:
                raise ValueError("per-row reduced axes need a batch with one entry per row")
            self.use_xy = np.array([a == "xy" for a in axes])

    # --- state -------------------------------------------------------------------------------

    def reset(self, inp: ControllerInput, throttle: Any = 0.0) -> None:
        """Start the filters in steady state at the current measurements (on engaging)."""
        xp = self.xp
        phi, theta, _ = zxy_from_quat(*inp.attitude_q, xp=xp)
        self.motor = xp.as_value(throttle) if self.batch else float(throttle)
        if self.batch:
            self.motor = self.motor + np.zeros(self.n)
        values = self._filter_inputs(inp, phi, theta, aoa_fallback=theta)
        values = [xp.as_value(v) + (np.zeros(self.n) if self.batch else 0.0) for v in values]
        self.bank = (StackedLowPassBank if self.batch else LowPassBank)(self.filter_coeffs, values)
        self.last_filtered = list(values)
        finite = xp.isfinite(values[0])
        for value in values[1:]:
            finite = finite & xp.isfinite(value)
        self.initialized = finite   # rows started from non-finite values start again when valid
        self.reduced_prev = self._full(False)
        self.reduced_time_s = self._full(0.0)
        self.status_full = None
        self.status_reduced = None

    def _filter_inputs(self, inp: ControllerInput, phi: Any, theta: Any, aoa_fallback: Any) -> list[Any]:
        """The eight filtered signals, in filter-bank order; AoA replaced where the vane has no reading."""
        vane_reading = inp.aoa_valid & self.xp.isfinite(inp.aoa_rad)
        return [*inp.accel_ned_mps2, phi, theta, self.motor,
                self.xp.where(vane_reading, inp.aoa_rad, aoa_fallback), inp.airspeed_mps]

    # --- the step ----------------------------------------------------------------------------

    def step(self, inp: ControllerInput, ref: Reference) -> ControllerOutput:
        xp, p, fl = self.xp, self.p, self.flags
        if self.bank is None:
            self.reset(inp)
        assert self.bank is not None
        g = p.gravity_mps2
        phi_m, theta_m, psi = zxy_from_quat(*inp.attitude_q, xp=xp)

        # Inputs that are not finite must not enter the filter state: those rows keep their state
        # (and motor model) untouched and the step is marked invalid.
        required = [*inp.position_ned_m, *inp.velocity_ned_mps, *inp.accel_ned_mps2, phi_m, theta_m,
                    psi, inp.airspeed_mps]
        ok = xp.isfinite(required[0])
        for value in required[1:]:
            ok = ok & xp.isfinite(value)
        qw, qx, qy, qz = inp.attitude_q
        norm_sq = qw * qw + qx * qx + qy * qy + qz * qz
        ok = ok & xp.isfinite(norm_sq) & (xp.abs(norm_sq - 1.0) < QUATERNION_NORM_TOL)
        vane_reading = inp.aoa_valid & xp.isfinite(inp.aoa_rad)
        fresh = ok & xp.logical_not(self.initialized)
        if xp.any(fresh):
            start = self._filter_inputs(inp, phi_m, theta_m, aoa_fallback=theta_m)
            if self.batch:
                self.bank.reset_where(fresh, start)
                self.last_filtered = [xp.where(fresh, v, old) for v, old in zip(start, self.last_filtered)]
            else:
                self.bank.reset(start)
                self.last_filtered = list(start)
            self.initialized = self.initialized | fresh
        last = self.last_filtered
        # without a vane reading the AoA filter holds its last output
        raw = self._filter_inputs(inp, phi_m, theta_m, aoa_fallback=last[6])
        all_ok = xp.all(ok)
        if not all_ok:
            raw = [xp.where(ok, raw[i], last[i]) for i in range(8)]
            snapshot = self.bank.snapshot()
        filt = self.bank.update(raw)
        if not all_ok:
            self.bank.restore_where(xp.logical_not(ok), snapshot, xp)
            filt = [xp.where(ok, filt[i], last[i]) for i in range(8)]
        self.last_filtered = filt
        an_f, ae_f, ad_f, phi_f, th_f, thr_f, aoa_f, v_f = filt
        thrust_f = thr_f * self.thrust_max

        # 1. position -> speed -> acceleration setpoints (per NED axis)
        kp, kv = self.position_gain, self.speed_gain
        err = [ref.position_ned_m[i] - inp.position_ned_m[i] for i in range(3)]
        vsp = [kp[0] * err[0], kp[1] * err[1],
               xp.clip(kp[2] * err[2], -p.climb_speed_max_mps, p.descent_speed_max_mps)]
        asp = [kv[i] * (vsp[i] - inp.velocity_ned_mps[i]) for i in range(3)]
        a_h_max = p.accel_horizontal_base_mps2 + p.accel_horizontal_per_airspeed_mps2 * (
            v_f / p.cruise_airspeed_mps)
        a_h = xp.sqrt(asp[0] * asp[0] + asp[1] * asp[1])
        shrink = xp.where(a_h > a_h_max, a_h_max / xp.maximum(a_h, 1e-12), 1.0)
        asp = [asp[0] * shrink, asp[1] * shrink, xp.clip(asp[2], -p.accel_up_max_mps2,
                                                         p.accel_down_max_mps2)]
        eh, ev = p.accel_error_horizontal_max_mps2, p.accel_error_vertical_max_mps2
        v = [xp.clip(asp[0] - an_f, -eh, eh), xp.clip(asp[1] - ae_f, -eh, eh),
             xp.clip(asp[2] - ad_f, -ev, ev)]

        # 3. lift and drag terms: AoA polar (AOS-E) or pitch model (BASE). Without a usable vane
        # reading (none, or below its minimum airspeed) an AoA preset flies BASE's lift model: pitch
        # is no stand-in for the AoA in an updraft (they differ by the flow angle, 0.1-0.2 rad at a
        # hover), and the polar at the pitch angle would predict far too little, even negative, lift.
        vane_ok = vane_reading & (v_f >= p.vane_min_airspeed_mps)
        alpha = xp.where(vane_ok, aoa_f, th_f)
        polar_lift = fl["aoa_effectiveness"] & vane_ok
        alpha_model = xp.clip(xp.where(polar_lift, aoa_f, th_f), p.aoa_model_min_rad, p.aoa_model_max_rad)
        airspeed = xp.maximum(v_f, p.vane_min_airspeed_mps)
        qv2 = self.q_over_m * airspeed * airspeed
        cl, dcl, _, dcd = self.aero.lift_and_drag(alpha_model, xp)
        lift = xp.where(polar_lift, -qv2 * cl, -g * xp.cos(th_f))
        lift_slope = xp.where(polar_lift, -qv2 * dcl, -qv2 * self.config.aero.pitch_lift_slope_per_rad)
        drag_slope = xp.where(fl["drag_term"], -qv2 * dcd, 0.0)
        res = p.research
        thrust_in_g = g * xp.sin(th_f) if res.anchor_thrust_from_pitch else thrust_f
        G = effectiveness(phi_f, th_f, psi, thrust_in_g, lift, lift_slope, drag_slope, xp)
        if res.allocation_frame == "heading":
            G, v = rotate_rows_to_heading(G, v, psi, xp)

        # 4. bounds and preferences of du = [roll, pitch, thrust]
        lo_phi, hi_phi = -p.max_bank_rad - phi_f, p.max_bank_rad - phi_f
        lo_th = p.pitch_min_rad - th_f
        hi_th_static = p.pitch_max_rad - th_f
        hi_th_aoa = p.critical_aoa_rad - alpha
        aoa_lim = fl["aoa_limit"] & vane_ok & (v_f > p.aoa_limit_min_airspeed_mps)
        aoa_limit_active = aoa_lim & (hi_th_aoa < hi_th_static)
        hi_th = xp.maximum(xp.where(aoa_limit_active, hi_th_aoa, hi_th_static), lo_th)
        if res.anchor_thrust_bounds:
            full_scale = res.anchor_motor_full_scale
            lo_t, hi_t = -thr_f * full_scale, (1.0 - thr_f) * full_scale
        else:
            lo_t, hi_t = -thrust_f, self.thrust_max - thrust_f
        lo, hi = [lo_phi, lo_th, lo_t], [hi_phi, hi_th, hi_t]
        pref = [-phi_f, -th_f, lo_t]
        w = p.wls
        full = solve_wls(G, v, w.wv, w.wu, w.gamma, pref, lo, hi, xp, anchor=res.anchor_active_set,
                         initial_status=self.status_full)
        # (every row valid, the usual batch step: the selections would return their first operand)
        every_ok = self.batch and bool(all_ok)
        self.status_full = list(full.status) if every_ok else [xp.where(ok, s, 0) for s in full.status]
        pinned = full.status[2] == -1

        # 5. switching: reduced 2-axis problem with thrust held at zero
        sw = p.switching
        thrust_cmd_full = thrust_f + full.du[2]
        stay = self.reduced_prev & (((sw.release_margin_mps2 > 0.0) & (thrust_cmd_full < sw.release_margin_mps2))
                                    | (self.reduced_time_s < sw.min_hold_s))
        reduced = fl["switching"] & (pinned | stay)
        du = list(full.du)
        mode: Any = xp.where(reduced, 0, 0)
        iterations = full.iterations
        use_xy = xp.where(fl["axes_fixed"], fl["axes_fixed_xy"], self.use_xy)
        floating = reduced & fl["height_float"] & use_xy
        if xp.any(reduced):
            du_t_zero = -thrust_f
            (rows_a, rows_b), (va, vb) = reduced_rows(G, v, use_xy, xp)
            va = va - rows_a[2] * du_t_zero
            vb = vb - rows_b[2] * du_t_zero
            red = solve_wls([[rows_a[0], rows_a[1]], [rows_b[0], rows_b[1]]], [va, vb], w.reduced_wv,
                            w.reduced_wu, w.gamma, pref[:2], lo[:2], hi[:2], xp,
                            anchor=res.anchor_active_set, initial_status=self.status_reduced,
                            needed=reduced)
            self.status_reduced = [xp.where(reduced, s, 0) for s in red.status]
            du = [xp.where(reduced, red.du[0], du[0]), xp.where(reduced, red.du[1], du[1]),
                  xp.where(reduced, du_t_zero, du[2])]
            mode = xp.where(reduced, xp.where(use_xy, MODE_REDUCED_XY, MODE_REDUCED_YZ), MODE_FULL)
            iterations += red.iterations
            if xp.any(floating):
                # Bounded height float: the xy problem plus the height row, whose weight is zero while
                # the height has floated less than height_float_m from the reference and grows to
                # height_float_weight (relative to the along-wind row) over height_float_ramp_m more: the
                # aircraft settles where zero throttle balances the updraft if that is near, and comes
                # back as far as a compromise with the along-wind position allows if not.
                excess = (xp.abs(err[2]) - sw.height_float_m) / sw.height_float_ramp_m
                w_z = w.reduced_wv[0] * sw.height_float_weight * xp.clip(excess, 0.0, 1.0)
                rows3 = [[G[i][0], G[i][1]] for i in range(3)]
                v3 = [v[i] - G[i][2] * du_t_zero for i in range(3)]
                fl3 = solve_wls(rows3, v3, [w.reduced_wv[0], w.reduced_wv[1], w_z], w.reduced_wu, w.gamma,
                                pref[:2], lo[:2], hi[:2], xp, anchor=res.anchor_active_set, needed=floating)
                du = [xp.where(floating, fl3.du[0], du[0]), xp.where(floating, fl3.du[1], du[1]), du[2]]
                iterations += fl3.iterations
        elif self.status_reduced is not None:
            # no row reduced: every row's warm start is cleared, as it is for the rows that are not
            # reduced when others are, so a row's steps do not depend on the other rows of a batch
            self.status_reduced = [xp.where(reduced, s, 0) for s in self.status_reduced]
        if every_ok:
            self.reduced_time_s = xp.where(reduced, self.reduced_time_s + self.dt, 0.0)
            self.reduced_prev = reduced
        else:
            self.reduced_time_s = xp.where(ok, xp.where(reduced, self.reduced_time_s + self.dt, 0.0),
                                           self.reduced_time_s)
            self.reduced_prev = xp.where(ok, reduced, self.reduced_prev)

        # 6. commands
        roll = xp.clip(phi_f + du[0], -p.max_bank_rad, p.max_bank_rad)
        pitch = xp.clip(th_f + du[1], p.pitch_min_rad, p.pitch_max_rad)
        yaw = ref.heading_rad
        throttle = xp.clip((thrust_f + du[2]) / self.thrust_max, 0.0, 1.0)
        q = quat_from_zxy(roll, pitch, yaw, xp)
        valid = ok & xp.isfinite(throttle) & xp.isfinite(q[0]) & xp.isfinite(q[1]) & \
            xp.isfinite(q[2]) & xp.isfinite(q[3])
        self.motor = xp.where(valid, self.motor + self.motor_alpha * (throttle - self.motor), self.motor)

        record = StepRecord(
            position_error_m=err, speed_sp_mps=vsp, accel_sp_mps2=asp, accel_filt_mps2=[an_f, ae_f, ad_f],
            v_mps2=v, G=G, du=du, du_full=full.du, du_lo=lo, du_hi=hi, thrust_in_g_mps2=thrust_in_g,
            mode=mode, thrust_pinned=pinned,
            aoa_limit_active=aoa_limit_active, roll_filt_rad=phi_f, pitch_filt_rad=th_f,
            thrust_filt_mps2=thrust_f, aoa_used_rad=alpha_model, airspeed_used_mps=airspeed,
            lift_mps2=lift, lift_slope_mps2=lift_slope, drag_slope_mps2=drag_slope,
            wls_iterations=iterations, wls_converged=full.converged)
        return ControllerOutput(roll, pitch, yaw, throttle, q, valid, record)
