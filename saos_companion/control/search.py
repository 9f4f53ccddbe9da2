"""Soaring position search (after AOSoar: ``run_soaring_search`` and ``move_wp`` in the original implementation,
tudelft/paparazzi branch never_landing_drone, sw/airborne/firmwares/rotorcraft/guidance/
guidance_indi_hybrid_fixedwing_soaring.c), our own version (docs/controller.md).

The search moves the reference, not the aircraft: where the aircraft can hover with zero throttle
and without moving is unknown beforehand and moves with the wind. At ``rate_hz`` it averages a
cost — throttle, along-wind and vertical ground speed, pitch rate (weights in ``SearchParams``) —
since its last decision. It decides when the aircraft has stayed within ``arrival_radius_m`` of the
reference for ``dwell_s`` (or after ``timeout_s`` regardless):
- mean cost <= threshold: stay; the next move starts in a fresh random direction;
- otherwise hill-climb in the vertical plane along the wind: keep the last direction while the cost
  improves, step back the opposite way when it got worse (and forget the direction), a first move
  in a seeded random direction; the step grows with the cost;
- the reference is clamped into ``box_ned_m`` and above ``min_height_m``; the best position found is
  remembered, and after ``max_steps`` moves the search returns there and stays;
- an aircraft pushed more than ``follow_radius_m`` away cannot hold the reference: the reference
  jumps to where the aircraft is and the search starts over from there; if it was pushed at idle
  throttle it has more updraft than it can use, and the reference goes ``pushed_climb_m`` higher
  (over a slope the updraft weakens with height; the original only re-placed the reference).

One class for one aircraft or a batch: every state is an (N,) array (the search runs at a low rate,
so numpy's per-call cost does not matter at N = 1).
"""

from __future__ import annotations

import numpy as np

from ..config import SearchParams

IDLE, RUNNING, PAUSED, DONE = 0, 1, 2, 3
STATE_NAMES = {IDLE: "idle", RUNNING: "running", PAUSED: "paused", DONE: "done"}
ANGLES = np.radians(np.arange(8) * 45.0)     # direction k in the (along-wind, up) plane; k and k + 4 opposite


class PositionSearch:
    def __init__(self, params: SearchParams, reference_ned, heading_rad, n: int | None = None):
        self.p = params
        self.n = 1 if n is None else n
        ref = np.asarray(reference_ned, dtype=float).reshape(3, -1)
        self.initial = np.broadcast_to(ref, (3, self.n)).copy()
        self.heading = np.broadcast_to(np.asarray(heading_rad, dtype=float), (self.n,)).copy()
        self.rng = np.random.default_rng(params.seed)
        self.period_s = 1.0 / params.rate_hz
        self.reset()

    def ticks_per_update(self, control_rate_hz: float) -> int:
        """Run the search every this many control ticks (its own rate inside the control loop)."""
        return max(int(round(control_rate_hz / self.p.rate_hz)), 1)

    # --- control --------------------------------------------------------------------------

    def reset(self, rows=None) -> None:
        """Back to the initial reference, nothing learnt (all rows, or a mask)."""
        m = np.ones(self.n, bool) if rows is None else np.asarray(rows, bool)
        if not hasattr(self, "ref"):
            self.ref = self.initial.copy()
            self.state = np.full(self.n, IDLE)
            self.best_ref = self.initial.copy()
            for name in ("mean", "count", "since", "arrived_for", "steps"):
                setattr(self, name, np.zeros(self.n))
            self.prev_cost = np.full(self.n, np.nan)
            self.prev_dir = np.full(self.n, -1)
            self.best_cost = np.full(self.n, np.inf)
        self.ref[:, m] = self.initial[:, m]
        self.best_ref[:, m] = self.initial[:, m]
        for name in ("mean", "count", "since", "arrived_for", "steps"):
            getattr(self, name)[m] = 0.0
        self.prev_cost[m] = np.nan
        self.prev_dir[m] = -1
        self.best_cost[m] = np.inf
        self.state[m] = IDLE

    def start(self, rows=None) -> None:
        m = np.ones(self.n, bool) if rows is None else np.asarray(rows, bool)
        self.state[m & (self.state != DONE)] = RUNNING

    def pause(self, rows=None) -> None:
        m = np.ones(self.n, bool) if rows is None else np.asarray(rows, bool)
        self.state[m & (self.state == RUNNING)] = PAUSED

    # --- one update at rate_hz ---------------------------------------------------------------

    def _unit(self, d):
        """NED unit vector of direction index d (array) for each row's heading."""
        along, up = np.cos(ANGLES[d]), np.sin(ANGLES[d])
        c, s = np.cos(self.heading), np.sin(self.heading)
        return np.stack([along * c, along * s, -up])

    def _clamp(self, ref: np.ndarray) -> np.ndarray:
        b = self.p.box_ned_m
        x = np.clip(ref[0], b[0], b[1])
        y = np.clip(ref[1], b[2], b[3])
        z = np.clip(ref[2], b[4], min(b[5], -self.p.min_height_m))
        return np.stack([x, y, z])

    def update(self, position, velocity, throttle, pitch_rate) -> np.ndarray:
        """Advance by one period; returns a mask of the rows whose reference moved."""
        p = self.p
        pos = np.asarray(position, dtype=float).reshape(3, -1)
        vel = np.asarray(velocity, dtype=float).reshape(3, -1)
        run = self.state == RUNNING
        moved = np.zeros(self.n, bool)
        if not run.any():
            return moved
        c, s = np.cos(self.heading), np.sin(self.heading)
        v_along = vel[0] * c + vel[1] * s
        cost = (p.throttle_weight * np.asarray(throttle, float).reshape(-1)
                + p.speed_weight * (np.abs(v_along) + np.abs(vel[2]))
                + p.pitch_rate_weight * np.abs(np.asarray(pitch_rate, float).reshape(-1)))
        cost = np.where(np.isfinite(cost), cost, np.inf)
        self.count = np.where(run, self.count + 1, self.count)
        self.mean = np.where(run, self.mean + (cost - self.mean) / np.maximum(self.count, 1), self.mean)
        self.since = np.where(run, self.since + self.period_s, self.since)
        dist = np.linalg.norm(pos - self.ref, axis=0)
        if p.follow_radius_m > 0.0:
            pushed = run & (dist > p.follow_radius_m)
            if pushed.any():                      # it cannot hold the reference: the reference follows it
                target = pos.copy()
                # pushed at idle throttle: too much updraft here, and updraft weakens with height over a slope
                idle = np.asarray(throttle, float).reshape(-1) <= p.idle_throttle
                target[2] = np.where(idle, target[2] - p.pushed_climb_m, target[2])
                self.ref[:, pushed] = self._clamp(target)[:, pushed]
                for name in ("mean", "count", "since", "arrived_for"):
                    getattr(self, name)[pushed] = 0.0
                self.prev_cost[pushed] = np.nan
                self.prev_dir[pushed] = -1
                moved |= pushed
                run = run & ~pushed
                dist = np.where(pushed, 0.0, dist)
        near = dist <= p.arrival_radius_m
        self.arrived_for = np.where(run & near, self.arrived_for + self.period_s, np.where(run, 0.0, self.arrived_for))
        decide = run & ((self.arrived_for >= p.dwell_s) | (self.since >= p.timeout_s))
        if decide.any():
            moved |= self._decide(decide)
        return moved

    def _decide(self, rows: np.ndarray) -> np.ndarray:
        p = self.p
        J = self.mean.copy()
        better_than_best = rows & (J < self.best_cost)
        self.best_cost = np.where(better_than_best, J, self.best_cost)
        self.best_ref[:, better_than_best] = self.ref[:, better_than_best]
        good = rows & (J <= p.cost_threshold)
        self.prev_cost[good] = np.nan             # stay; a later move starts afresh
        self.prev_dir[good] = -1
        move = rows & ~good
        fresh = move & (np.isnan(self.prev_cost) | (self.prev_dir < 0))
        improving = move & ~fresh & (J < self.prev_cost)
        worse = move & ~fresh & ~improving
        d = self.prev_dir.copy()
        d[fresh] = self.rng.integers(0, 8, int(fresh.sum()))
        d[worse] = (self.prev_dir[worse] + 4) % 8        # step back the way it came
        self.prev_cost = np.where(fresh | improving, J, self.prev_cost)
        self.prev_dir = np.where(fresh | improving, d, self.prev_dir)
        self.prev_cost[worse] = np.nan
        self.prev_dir[worse] = -1
        ratio = J / max(p.cost_threshold, 1e-12)
        step = np.where(ratio > 5, p.step_big_m, np.where(ratio > 3, p.step_mid_m,
                                                          np.where(ratio > 1.5, p.step_small_m, p.step_fine_m)))
        step = np.where(np.isfinite(J), step, p.step_small_m)
        dd = np.where(move, d, 0)
        new = self._clamp(self.ref + self._unit(dd) * np.where(move, step, 0.0))
        self.ref[:, move] = new[:, move]
        self.steps = np.where(move, self.steps + 1, self.steps)
        finished = move & (self.steps >= p.max_steps)
        if finished.any():                        # accept the best found
            self.ref[:, finished] = self.best_ref[:, finished]
            self.state[finished] = DONE
        for name in ("mean", "count", "since", "arrived_for"):
            getattr(self, name)[rows] = 0.0
        return move

    def names(self) -> list[str]:
        return [STATE_NAMES[int(s)] for s in self.state]


def distance_to_box(ref: np.ndarray, params: SearchParams) -> float:
    """How far outside the box (incl. the height floor) a reference is (0 inside) — for tests."""
    b = params.box_ned_m
    x, y, z = ref
    top = min(b[5], -params.min_height_m)
    return float(max(b[0] - x, x - b[1], b[2] - y, y - b[3], b[4] - z, z - top, 0.0))


__all__ = ["PositionSearch", "IDLE", "RUNNING", "PAUSED", "DONE", "STATE_NAMES", "distance_to_box"]
