"""Sweep settings as blocks of the runner (``sitl.runner``): ship, fly a chunk, join the chunks.

A :class:`SettingJob` is one setting flown at its references (every preset x variant group, or a
study's own groups): ``fly_setting`` flies the references lo..hi-1 of it as one batch
(``sweep.run_setting`` with the noise keyed on the global reference index) and ``join_setting``
puts the chunks back together into the :class:`~sitl.sweep.SettingResult` the whole batch gives,
row for row. ``portable`` makes a job that a worker without the files can fly: the contents of
every file the flight reads (a gridded wind's table, a controller polar that is not bundled) ride
along and are written to the worker's temporary folder, once per content.
"""

from __future__ import annotations

import hashlib
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from saos_companion.control.aero import BUNDLED_POLARS

from .runner import Block
from .sweep import Group, Setting, SettingResult, plan_groups, run_setting

SHIPPED_DIR = "saos-companion-shipped"     # under the worker's temporary folder


@dataclass
class SettingJob:
    setting: Setting
    refs: np.ndarray                         # (3, M)
    starts: np.ndarray                       # (3, M)
    groups: list[Group] | None = None        # None: the setting's presets x variants
    record_trajectory: bool = True
    files: dict[str, bytes] = field(default_factory=dict)    # original path -> contents (``portable``)

    @property
    def references(self) -> int:
        return self.refs.shape[1]

    def plan(self, m: int) -> list[Group]:
        """The groups for a batch of ``m`` references (each group m consecutive rows)."""
        if self.groups is None:
            sw = self.setting.sweep
            return plan_groups(sw.preset_list(), sw.variants(self.setting.aircraft), m)
        return [Group(g.preset, g.variant, slice(i * m, (i + 1) * m), g.position_gain_per_s)
                for i, g in enumerate(self.groups)]

    def block(self, label: str | None = None) -> Block:
        return Block(fly_setting, portable(self), self.references, self.setting.label if label is None else label,
                     runs_per_reference=len(self.plan(1)))


def _polar_path(setting: Setting) -> str | None:
    polar = setting.aircraft.aero.polar
    return None if polar in BUNDLED_POLARS else str(Path(polar))    # as the batch controller opens it


def _grid_path(setting: Setting) -> str | None:
    cfg = setting.wind_cfg
    return cfg.grid.path if cfg.type == "grid" and cfg.grid.path else None


def shipped_files(setting: Setting) -> dict[str, bytes]:
    """The contents of the files a flight of ``setting`` reads (read here, once)."""
    return {path: Path(path).read_bytes() for path in (_polar_path(setting), _grid_path(setting)) if path is not None}


def portable(job: SettingJob) -> SettingJob:
    """The job with the contents of the files its flight reads."""
    return replace(job, files={**shipped_files(job.setting), **job.files})


def _local_copy(path: str, data: bytes) -> str:
    digest = hashlib.sha256(data).hexdigest()[:32]
    target = Path(tempfile.gettempdir()) / SHIPPED_DIR / digest / Path(path).name
    if not target.is_file() or target.stat().st_size != len(data):
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_name(target.name + f".{digest[:8]}.part")
        partial.write_bytes(data)
        partial.replace(target)                 # atomic: another worker may be writing the same file
    return str(target)


def localise(setting: Setting, files: dict[str, bytes]) -> Setting:
    """``setting`` reading the shipped copies of its files instead of the original paths."""
    s = setting
    if not files:
        return s
    polar, grid = _polar_path(s), _grid_path(s)
    if polar in files:
        s = replace(s, aircraft=replace(s.aircraft, aero=replace(s.aircraft.aero,
                                                                 polar=_local_copy(polar, files[polar]))))
    if grid in files:
        s = replace(s, wind_cfg=replace(s.wind_cfg, grid=replace(s.wind_cfg.grid,
                                                                 path=_local_copy(grid, files[grid]))))
    return s


def fly_setting(job: SettingJob, lo: int, hi: int, progress: Callable[[float], None] | None = None) -> SettingResult:
    """References lo..hi-1 of the job as one batch (``progress`` gets the fraction flown)."""
    setting = localise(job.setting, job.files)
    duration = setting.sweep.duration_s
    result = run_setting(setting, job.refs[:, lo:hi], job.starts[:, lo:hi],
                         (lambda t: progress(t / duration)) if progress else None, groups=job.plan(hi - lo),
                         record_trajectory=job.record_trajectory, first_reference=lo)
    result.setting = job.setting                # the client's (the original file paths)
    result.reference_ids = np.arange(lo, hi)
    return result


def _rows(a: np.ndarray, groups: int) -> np.ndarray:
    return a.reshape(groups, -1, *a.shape[1:])


def join_setting(job: SettingJob, pieces: Sequence[tuple[int, int, SettingResult]]) -> SettingResult | None:
    """The chunks (in reference order) as one result: rows group by group, the references in order.
    References that failed are left out (``reference_ids`` says which are in); None if none is."""
    if not pieces:
        return None
    ids = np.concatenate([np.arange(lo, hi) for lo, hi, _ in pieces])
    first = pieces[0][2]
    g = len(first.groups)
    metrics: dict[str, Any] = {}
    for key in first.metrics:
        parts = [np.asarray(p.metrics[key]) for _, _, p in pieces]
        metrics[key] = np.concatenate([_rows(a, g) for a in parts], axis=1).reshape(-1, *parts[0].shape[1:])
    t = first.trajectory.shape[0]
    trajectory = (np.concatenate([p.trajectory.reshape(t, 3, g, hi - lo) for lo, hi, p in pieces], axis=3)
                  .reshape(t, 3, -1) if t else np.zeros((0, 3, g * ids.size), dtype=np.float32))
    run_logs: dict = {}
    for _, _, p in pieces:
        run_logs.update(p.run_logs)
    return SettingResult(job.setting, job.refs[:, ids], job.starts[:, ids], job.plan(ids.size), metrics,
                         first.trajectory_t, trajectory, first.axis_heading_rad, sum(p.wall_s for _, _, p in pieces),
                         run_logs, reference_ids=ids, cpu_s=sum(p.cpu_s for _, _, p in pieces))
