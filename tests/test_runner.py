"""The runner (sitl/runner.py): a job split into chunks of references flies run for run as one batch does,
in this process or on Dask; faults (a killed worker, a chunk that raises, Ctrl-C) and a worker without
the files.

One two-worker LocalCluster serves the module (started once, its workers forked as the runner's
embedded cluster starts them); flights are a few references and short, with short protocol windows,
so that every split is cheap.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from saos_companion.cli import main
from saos_companion.control.aero import BUNDLED_POLARS
from sitl.jobs import SettingJob, fly_setting, join_setting
from sitl.runner import Block, Interrupted, RunOptions, run
from sitl.search_study import StudyParams, bad_starts, run_search_study
from sitl.sweep import load_sweep_params, parse_vary, resolve_settings, run_sweep, sweep_jobs
from sitl.wind import load_wind_config, steady_wind
from sitl.wind.gridded import tabulate, write_npz

distributed = pytest.importorskip("distributed")

# 8 references x BASE, SAOS; 6 s flights, two 2 s windows after a 2 s transient; every random knob on
# (sensor noise by default, turbulence with gusts, heading errors), so a seed keyed on the chunk would show
SMALL = {"references": 8, "duration_s": 6.0, "presets": "BASE,SAOS", "protocol.drop_s": 2.0,
         "protocol.window_s": 2.0, "protocol.circling.analysis_s": 4.0}
RANDOM = ["wind.turbulence.intensity=0.02", "wind.turbulence.gust_rate_per_min=20",
          "plant.inner_loop.heading_disturbance_deg=2"]


@pytest.fixture(scope="module")
def cluster():
    """A two-worker LocalCluster for the module: its scheduler's address, and the cluster (to find pids)."""
    from distributed import LocalCluster

    from sitl.runner import _embedded_config
    with _embedded_config():          # for the module: a killed worker's restart is forked too (quick)
        lc = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                          silence_logs=logging.ERROR)
        try:
            yield lc
        finally:
            lc.close()


def _settings(values=SMALL, knobs=RANDOM):
    return resolve_settings(load_sweep_params(values), parse_vary(knobs), values)


def _same(a, b) -> list[str]:
    """The metrics and trajectories that differ between two results of the same runs (empty: none)."""
    bad = []
    for key, v in a.metrics.items():
        v, w = np.asarray(v), np.asarray(b.metrics[key])
        equal = np.array_equal(v, w, equal_nan=True) if v.dtype.kind == "f" else np.array_equal(v, w)
        if not equal:
            bad.append(key)
    if not np.array_equal(a.trajectory, b.trajectory, equal_nan=True):
        bad.append("trajectory")
    return bad


def test_a_sweep_flies_run_for_run_the_same_in_one_batch_in_chunks_and_on_two_workers(cluster):
    settings = _settings()
    whole = run_sweep(settings).settings[0]                      # one batch, in this process
    assert whole.metrics["diverged"].size == 16 and len(set(whole.metrics["run_class"])) > 1
    seen = []
    for options in (RunOptions(workers=1, chunk=7), RunOptions(scheduler=cluster.scheduler_address, chunk=1)):
        progress, parts = [], []
        result = run_sweep(settings, options, lambda done, total, part: (progress.append((done, total)),
                                                                         parts.append(part)))
        split = result.settings[0]
        assert _same(whole, split) == [], options
        assert list(split.reference_ids) == list(range(8))
        chunks = {1: 8, 7: 2}[options.chunk]
        assert result.outcome.chunks == chunks and progress[-1] == (chunks, chunks)
        assert any(0.0 < p < 1.0 for p in parts)       # the running chunks report their share, on Dask too
        seen.append(result.outcome.where)
    assert "in this process" in seen[0] and "on 2 worker(s) of the Dask cluster at" in seen[1]
    # and the random knobs act (the comparison above has something to lose): without them, another run
    quiet = run_sweep(_settings({**SMALL, "references": 1, "presets": "BASE"}, [])).settings[0]
    assert not np.array_equal(quiet.trajectory[:, :, 0], whole.trajectory[:, :, 0])


def test_the_default_embedded_cluster_splits_a_sweep_per_worker_and_flies_it_as_one_batch():
    """What ``saos sweep --workers 2`` does: its own LocalCluster (workers forked on Linux, with the
    package this process imported), one chunk per worker, the same runs as the one batch."""
    settings = _settings({**SMALL, "references": 4, "duration_s": 4.0})
    whole = run_sweep(settings).settings[0]
    result = run_sweep(settings, RunOptions(workers=2))
    assert result.outcome.where == "on an embedded Dask cluster of 2 worker(s)" and result.outcome.chunks == 2
    assert _same(whole, result.settings[0]) == []


def test_the_sweep_command_on_a_cluster_writes_what_it_writes_in_process(cluster, tmp_path, capsys):
    args = ["sweep", "--refs", "3", "--duration", "6", "--presets", "BASE,SAOS", "--no-plots",
            "--set", "protocol.drop_s=2", "--set", "protocol.window_s=2", "--vary", "wind.turbulence.intensity=0,0.02"]
    assert main([*args, "--workers", "1", "--out", str(tmp_path / "serial")]) == 0
    assert main([*args, "--scheduler", cluster.scheduler_address, "--chunk", "2", "--out", str(tmp_path / "dask")]) == 0
    printed = capsys.readouterr().out
    assert "4 chunk(s) on 2 worker(s) of the Dask cluster at" in printed
    serial, dask = ((tmp_path / d / "runs.csv").read_text() for d in ("serial", "dask"))
    assert serial == dask and len(serial.splitlines()) == 1 + 2 * 2 * 3     # in order: settings, presets, refs
    rows = [json.loads((tmp_path / d / "summary.json").read_text())["settings"] for d in ("serial", "dask")]
    assert [s["rows"] for s in rows[0]] == [s["rows"] for s in rows[1]]


def _fly_and_tell(job, lo, hi, progress=None):
    return os.getpid(), fly_setting(job, lo, hi, progress)


def test_a_killed_worker_s_chunks_fly_again_elsewhere_with_the_same_result(cluster):
    import cloudpickle
    cloudpickle.register_pickle_by_value(sys.modules[__name__])      # the workers cannot import this module
    values = {**SMALL, "references": 6, "presets": "BASE"}
    job = sweep_jobs(_settings(values))[0]
    whole = join_setting(job, [(0, 6, fly_setting(job, 0, 6))])
    killed = []

    def arrived(b, lo, hi, piece):
        if not killed:                       # the first chunk in: kill the worker that flew it
            killed.append(piece[0])
            os.kill(piece[0], signal.SIGKILL)

    block = Block(_fly_and_tell, job, 6, "killed", runs_per_reference=1)
    outcome = run([block], RunOptions(scheduler=cluster.scheduler_address, chunk=1), on_piece=arrived)
    assert not outcome.failures and len(outcome.pieces[0]) == 6
    pids = [piece[0] for _, _, piece in outcome.pieces[0]]
    assert pids.count(killed[0]) == 1        # it flew its first chunk only; its queue went to the others
    result = join_setting(job, [(lo, hi, piece[1]) for lo, hi, piece in outcome.pieces[0]])
    assert _same(whole, result) == []
    from distributed import Client
    with Client(cluster.scheduler_address, set_as_default=False) as client:
        client.wait_for_workers(2, timeout=60)          # the nanny has restarted it, for the next tests


def _which_worker(payload, lo, hi, progress=None):
    return os.getpid()


def test_the_chunks_are_dealt_out_over_the_workers_not_queued_where_the_payload_is(cluster):
    """Every chunk depends on its block's payload, which one worker holds first: the chunks go to every
    worker at once, not all to that one (the others would get theirs only by work stealing, a second
    or more later, and a chunk shorter than that never)."""
    import cloudpickle
    from distributed import Client
    cloudpickle.register_pickle_by_value(sys.modules[__name__])      # the workers cannot import this module
    with Client(cluster.scheduler_address, set_as_default=False) as client:
        client.wait_for_workers(2, timeout=60)
    for _ in range(3):
        outcome = run([Block(_which_worker, np.zeros(1000), 2, "spread")],
                      RunOptions(scheduler=cluster.scheduler_address, chunk=1))
        pids = [piece for _, _, piece in outcome.pieces[0]]
        assert len(set(pids)) == 2, pids


@dataclass
class _Failing:
    job: SettingJob
    bad_reference: int


def _fly_or_fail(payload, lo, hi, progress=None):
    if lo <= payload.bad_reference < hi:
        raise FloatingPointError(f"the plant blew up\n  at reference {payload.bad_reference}")
    return fly_setting(payload.job, lo, hi, progress)


@pytest.mark.parametrize("where", ["process", "dask"])
def test_a_chunk_that_raises_is_one_line_naming_its_reference_and_the_rest_is_kept(where, cluster, capsys):
    import cloudpickle
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    values = {**SMALL, "references": 4, "duration_s": 4.0}
    job = sweep_jobs(_settings(values, []))[0]
    whole = join_setting(job, [(0, 4, fly_setting(job, 0, 4))])
    options = RunOptions(workers=1, chunk=2) if where == "process" else RunOptions(scheduler=cluster.scheduler_address,
                                                                                   chunk=2)
    outcome = run([Block(_fly_or_fail, _Failing(job, 1), 4, "default", runs_per_reference=2)], options)
    assert [f.line() for f in outcome.failures] == [
        "default: reference 1 failed: FloatingPointError: the plant blew up at reference 1"]
    assert outcome.missing_runs == 2
    kept = join_setting(job, outcome.pieces[0])
    assert list(kept.reference_ids) == [0, 2, 3]
    rows = np.r_[0, 2, 3, 4, 6, 7]                # BASE at references 0, 2, 3, then SAOS
    for key in ("window_std_m", "run_class", "throttle_integral_s"):
        assert np.array_equal(np.asarray(kept.metrics[key]), np.asarray(whole.metrics[key])[rows]), key
    from rich.console import Console

    from sitl.commands import report_outcome
    assert report_outcome(outcome, Console(file=open(os.devnull, "w"))) is True
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["default: reference 1 failed: FloatingPointError: the plant blew up at reference 1",
                   "2 run(s) missing: the tables and files hold the others"]


def test_a_worker_without_the_files_flies_a_gridded_wind_and_a_polar_from_their_shipped_contents(cluster, tmp_path):
    h = 0.1
    axes = tuple(np.round(np.arange(lo, hi + h / 2, h), 9) for lo, hi in ((-1.0, 3.0), (-0.8, 0.8), (-4.5, 0.0)))
    write_npz(tabulate(steady_wind(load_wind_config("ojf_ramp")), axes), tmp_path / "tunnel.npz")
    (tmp_path / "tunnel.yaml").write_text("type: grid\ngrid:\n  path: tunnel.npz\n")
    polar = tmp_path / "my_polar.csv"
    polar.write_bytes(Path(BUNDLED_POLARS["naca1410"]).read_bytes())
    values = {**SMALL, "references": 3, "duration_s": 4.0, "wind": str(tmp_path / "tunnel.yaml")}
    settings = resolve_settings(load_sweep_params(values), [], values, fixed={"aircraft.aero.polar": str(polar)})
    job = sweep_jobs(settings)[0]
    assert job.setting.aircraft.aero.polar == str(polar) and job.setting.wind_cfg.grid.path.endswith("tunnel.npz")
    whole = join_setting(job, [(0, 3, fly_setting(job, 0, 3))])
    block = job.block()                      # reads the files' contents
    for f in tmp_path.iterdir():
        f.unlink()                           # no shared disk: the workers cannot open the originals
    outcome = run([block], RunOptions(scheduler=cluster.scheduler_address, chunk=2))
    assert not outcome.failures, [f.line() for f in outcome.failures]
    assert _same(whole, join_setting(job, outcome.pieces[0])) == []


def test_the_search_study_flies_the_same_in_chunks(cluster):
    setting = resolve_settings(load_sweep_params({}), [])[0]
    p = StudyParams(per_case=1, duration_s=8.0)
    starts = bad_starts(setting, p, np.random.default_rng(p.seed))
    starts = (starts[0][:, :2], starts[1][:2])
    one = {"configurations": (("SAOS", "yz"),), "fixed_reference": False}
    whole = run_search_study(setting, p, starts=starts, **one)
    split = run_search_study(setting, p, starts=starts, **one,
                             options=RunOptions(scheduler=cluster.scheduler_address, chunk=1))
    assert split.outcome.chunks == 2
    assert np.array_equal(whole.success_t, split.success_t, equal_nan=True)
    assert np.array_equal(whole.final_ref, split.final_ref)
    assert [repr(r) for r in whole.rows] == [repr(r) for r in split.rows]
    assert not np.array_equal(whole.final_ref[:, 0], starts[0][:, 0])       # the search moved it


def test_ctrl_c_cancels_the_chunks_and_leaves_a_readable_runs_csv(tmp_path):
    """A real Ctrl-C: SIGINT to the whole process group (the command, its embedded cluster's workers)."""
    out = tmp_path / "sw"
    cmd = [sys.executable, "-m", "saos_companion.cli", "sweep", "--refs", "6", "--duration", "10", "--presets", "BASE",
           "--set", "protocol.drop_s=2", "--set", "protocol.window_s=3", "--workers", "2", "--chunk", "1",
           "--no-plots", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))   # as in a terminal
    try:
        deadline = time.monotonic() + 150
        runs = out / "runs.csv"
        while time.monotonic() < deadline and proc.poll() is None:
            if runs.is_file() and len(runs.read_text().splitlines()) >= 2:
                break
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "Traceback" not in stdout
    assert [line for line in stderr.splitlines() if line.strip()] == [
        line for line in stderr.splitlines() if line.startswith("interrupted: ")] and "interrupted: " in stderr
    rows = list(csv.DictReader(runs.open()))
    assert 1 <= len(rows) < 6 and all(r["run_class"] and r["reference"] for r in rows)
    deadline = time.monotonic() + 20        # no worker left behind (an exited child is reaped by init)
    while time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.2)
    with pytest.raises(ProcessLookupError):
        os.killpg(proc.pid, 0)


def test_bad_runner_options_are_one_line(capsys):
    assert main(["sweep", "--workers", "0"]) == 2
    assert main(["sweep", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert main(["study", "gains", "--chunk", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["--workers: expected 1 or more, got 0",
                   "--workers and --scheduler: give one (a cluster's workers are its own)",
                   "--chunk: expected 1 or more references per chunk, got 0"]
    job = sweep_jobs(_settings({**SMALL, "references": 1}, []))[0]
    from saos_companion.params import ConfigError
    with pytest.raises(ConfigError, match=r"^--scheduler tcp://127.0.0.1:9: cannot connect"):
        run([job.block()], RunOptions(scheduler="tcp://127.0.0.1:9", connect_timeout_s=1.0))
    with pytest.raises(Interrupted):
        run([Block(_interrupt, None, 2)], RunOptions(workers=1))


def _interrupt(payload, lo, hi, progress=None):
    raise KeyboardInterrupt


def _without_wall(rows):
    return [repr({k: v for k, v in r.items() if k != "wall_s"}) for r in rows]


def test_every_study_flies_the_same_in_chunks_as_in_one_batch(cluster):
    """The gain map (its own groups of gains), the circling cases (the robustness study's runner too)
    and the fidelity study's case x plant blocks: rows identical, split or not."""
    from sitl import circling_study as cs
    from sitl import fidelity_study as fs
    from sitl import gain_study as gs
    values = {**SMALL, "references": 3, "duration_s": 4.0}
    setting = _settings(values, RANDOM[:1])[0]
    whole = gs.run_gain_map(setting, (0.5, 2.0), (1.5,))
    split = gs.run_gain_map(setting, (0.5, 2.0), (1.5,), RunOptions(scheduler=cluster.scheduler_address, chunk=2))
    assert split.outcome.chunks == 2 and len(whole.cells) == 2 * 1 * 2       # x gains x z gains x presets
    assert _without_wall(whole.cells) == _without_wall(split.cells)
    assert _same(whole.result, split.result) == []

    cases = [cs.CASES[0], cs.CASES[2]]
    one, _ = cs.run_cases(cases, values)
    chunked, outcome = cs.run_cases(cases, values, RunOptions(workers=1, chunk=1))
    assert outcome.chunks == 2 * 3 and [_without_wall(r) for r in one] == [_without_wall(r) for r in chunked]
    assert _without_wall(one[0]) != _without_wall(one[1])          # the cases differ: the comparison can fail

    small = {**values, "references": 2, "duration_s": 3.0, "presets": "SAOS"}
    rows, _ = fs.run_cases([0], small)
    chunked, outcome = fs.run_cases([0], small, RunOptions(workers=1, chunk=1))
    assert outcome.chunks == 2 * 2 and _without_wall(rows) == _without_wall(chunked)
    assert {r["plant"] for r in rows} == {"point_mass", "sixdof"}
