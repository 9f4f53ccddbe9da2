"""Benchmark: one full SAOS controller step, for one aircraft and for a batch of 1800.

Prints median and p99 of the step for BASE and SAOS at N = 1 and N = 1800, next to the baseline:
scipy.optimize.lsq_linear (method bvls) solving the same full allocation problems the step solved
(the allocation alone, so the ratio understates the whole step's advantage).
Targets: N = 1 median <= 100 us and p99 <= 250 us; N = 1800 median <= 3 ms.

    python bench/control_step.py [--steps 3000] [--batch-steps 200]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from rich.console import Console
from rich.table import Table
from scipy.optimize import lsq_linear

from saos_companion.config import load_aircraft_config
from saos_companion.control.frames import quat_from_zxy
from saos_companion.control.indi import ControllerInput, Reference, SaosController

RATE_HZ = 100.0


def hover_sequence(rng: np.random.Generator, n: int, steps: int):
    """Measurements of aircraft wandering around their reference in an updraft: smooth sines with
    an upward acceleration bias, so that thrust pins at zero on a good share of the steps."""
    t = np.arange(steps)[:, None] / RATE_HZ
    phase = rng.uniform(0, 2 * np.pi, (9, n))
    amp = rng.uniform(0.3, 1.0, (9, n))
    wave = lambda i, scale, f=0.2: scale * amp[i] * np.sin(2 * np.pi * f * t + phase[i])
    pos = (wave(0, 0.6), wave(1, 0.2), -2.0 + wave(2, 0.4))
    vel = (wave(3, 0.4), wave(4, 0.1), wave(5, 0.3))
    acc = (wave(6, 0.8, 0.5), wave(7, 0.3, 0.5), -0.3 + wave(8, 1.2, 0.5))
    q = quat_from_zxy(wave(1, 0.08, 0.4), 0.04 + wave(3, 0.08, 0.3), np.zeros_like(t + phase[0]))
    airspeed = 10.0 + wave(0, 1.5, 0.1)
    aoa = 0.12 + wave(4, 0.08, 0.3)
    return pos, vel, acc, q, airspeed, aoa


def inputs_at(seq, k, batch: bool) -> ControllerInput:
    pos, vel, acc, q, airspeed, aoa = seq
    pick = (lambda a: a[k]) if batch else (lambda a: float(a[k, 0]))
    return ControllerInput([pick(a) for a in pos], [pick(a) for a in vel], [pick(a) for a in acc],
                           [pick(a) for a in q], pick(airspeed), pick(aoa),
                           np.ones(airspeed.shape[1], bool) if batch else True)


def allocation_problem(cfg, rec, row=None):
    """The full WLS problem of one step, in lsq_linear's form."""
    w = cfg.controller.wls
    get = (lambda x: float(x)) if row is None else (lambda x: float(x[row]))
    G = np.array([[get(x) for x in r] for r in rec.G])
    v = np.array([get(x) for x in rec.v_mps2])
    lo = np.array([get(x) for x in rec.du_lo])
    hi = np.array([get(x) for x in rec.du_hi])
    pref = np.array([-get(rec.roll_filt_rad), -get(rec.pitch_filt_rad), lo[2]])
    A = np.vstack([w.gamma * np.diag(w.wv) @ G, np.diag(w.wu)])
    b = np.concatenate([w.gamma * np.asarray(w.wv) * v, np.asarray(w.wu) * pref])
    return A, b, lo, hi


def time_controller(cfg, preset: str, n: int | None, steps: int, seed: int):
    seq = hover_sequence(np.random.default_rng(seed), n or 1, steps)
    ctrl = SaosController(cfg, batch_size=n, preset=preset)
    ref = Reference([np.zeros(n), np.zeros(n), np.full(n, -2.0)], np.zeros(n)) if n else \
        Reference((0.0, 0.0, -2.0), 0.0)
    inputs = [inputs_at(seq, k, n is not None) for k in range(steps)]
    ctrl.reset(inputs[0])
    times, records, reduced = [], [], 0
    for k in range(steps):
        t0 = time.perf_counter_ns()
        out = ctrl.step(inputs[k], ref)
        times.append(time.perf_counter_ns() - t0)
        records.append(out.record)
        reduced += float(np.mean(out.record.mode != 0))
    return np.array(times[10:]) * 1e-9, records, reduced / steps


def time_baseline(cfg, records, n: int | None, steps: int):
    times = []
    for rec in records[10:10 + steps]:
        problems = [allocation_problem(cfg, rec)] if n is None else \
            [allocation_problem(cfg, rec, row) for row in range(n)]
        t0 = time.perf_counter_ns()
        for A, b, lo, hi in problems:
            lsq_linear(A, b, bounds=(lo, hi), method="bvls")
        times.append(time.perf_counter_ns() - t0)
    return np.array(times) * 1e-9


def fmt(seconds: float) -> str:
    return f"{seconds * 1e6:,.1f} us" if seconds < 1e-3 else f"{seconds * 1e3:,.2f} ms"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="timed steps for N = 1")
    parser.add_argument("--batch-steps", type=int, default=200, help="timed steps for N = 1800")
    parser.add_argument("--baseline-batch-steps", type=int, default=5,
                        help="steps of the N = 1800 lsq_linear baseline (1800 solves each)")
    args = parser.parse_args()
    cfg = load_aircraft_config("eclipson_c")
    table = Table("preset", "N", "step median", "step p99", "reduced share",
                  "lsq_linear median", "lsq_linear p99", "speed-up (median)",
                  title="One controller step (eclipson_c, 100 Hz settings)")
    verdicts = []
    for n, steps, base_steps in ((None, args.steps, args.steps), (1800, args.batch_steps, args.baseline_batch_steps)):
        for preset in ("BASE", "SAOS"):
            t, records, reduced = time_controller(cfg, preset, n, steps + 10, seed=1)
            b = time_baseline(cfg, records, n, base_steps)
            med, p99, bmed = np.median(t), np.percentile(t, 99), np.median(b)
            table.add_row(preset, str(n or 1), fmt(med), fmt(p99), f"{reduced:.0%}", fmt(bmed),
                          fmt(np.percentile(b, 99)), f"{bmed / med:.1f}x")
            if n is None:
                verdicts.append(f"N=1 {preset}: median {fmt(med)} (target 100 us) "
                                f"{'met' if med <= 100e-6 else 'MISSED'}, p99 {fmt(p99)} (target 250 us) "
                                f"{'met' if p99 <= 250e-6 else 'MISSED'}")
            else:
                verdicts.append(f"N=1800 {preset}: median {fmt(med)} (target 3 ms) "
                                f"{'met' if med <= 3e-3 else 'MISSED'}")
    console = Console(width=160)
    console.print(table)
    for line in verdicts:
        console.print(line)


if __name__ == "__main__":
    main()
