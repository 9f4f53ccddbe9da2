"""Wind fields: the analytic ramp's physics, the gridded field against scipy, turbulence, bad files."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from saos_companion.params import ConfigError
from sitl.wind import build_wind, load_wind_config, velocity
from sitl.wind.gridded import GriddedWind, GriddedWindParams, load_grid
from sitl.wind.ojf_ramp import OjfRampParams, OjfRampWind
from sitl.wind.turbulence import TurbulenceParams, TurbulentWind


def ramp(**kw) -> OjfRampWind:
    return OjfRampWind(OjfRampParams(**kw))


def at_tunnel(w: OjfRampWind, s, h, lateral=0.0):
    """NED point of tunnel coordinates (inverse of tunnel_coordinates), for a jet from `heading`."""
    ox, oy, oz = w.p.outlet_center_ned_m
    c, sn = w.cos_axis, w.sin_axis
    x = ox - s * c - lateral * sn
    y = oy - s * sn + lateral * c
    return np.asarray(x, float), np.asarray(y, float), np.asarray(oz - h, float)


def tunnel_wind(w, s, h, lateral=0.0):
    un, ue, ud = w.components(0.0, *at_tunnel(w, s, h, lateral))
    along = -(un * w.cos_axis + ue * w.sin_axis)
    return along, -ud


def test_tunnel_coordinates_round_trip():
    w = ramp(axis_heading_rad=math.radians(25.0), outlet_center_ned_m=(1.0, -2.0, 0.5))
    s, h, lat = np.array([0.3, 2.0]), np.array([1.0, 2.5]), np.array([-0.4, 0.2])
    s2, lat2, h2 = w.tunnel_coordinates(*at_tunnel(w, s, h, lat))
    assert np.allclose(s2, s) and np.allclose(h2, h) and np.allclose(lat2, lat)


def test_flow_follows_the_slope_and_weakens_with_height():
    w = ramp()
    mid = w.s_foot + 0.5 * (w.s_top - w.s_foot)
    surface = float(w.surface_height(mid))
    u, up = tunnel_wind(w, np.array([mid]), np.array([surface + 0.02]))
    assert math.degrees(math.atan2(up[0], u[0])) == pytest.approx(32.0, abs=3.0)
    heights = surface + np.array([0.1, 0.4, 0.8])
    _, ups = tunnel_wind(w, np.full(3, mid), heights)
    assert np.all(np.diff(ups) < 0)


def test_speed_up_over_the_top_edge_and_calm_far_upstream():
    w = ramp()
    u, _ = tunnel_wind(w, np.array([w.s_top]), np.array([w.h_ramp + 0.3]))
    assert u[0] > 1.2 * w.p.speed_mps
    u0, up0 = tunnel_wind(w, np.array([0.05]), np.array([2.6]))
    assert abs(up0[0]) < 0.15 * w.p.speed_mps


def test_linear_ramp_flow_is_divergence_free_before_the_foot():
    """The thin-obstacle flow is potential flow: du/ds + dw/dh = 0 where the surface is flat."""
    w = ramp(shear_layer_initial_m=0.001, jet_height_m=50.0, jet_width_m=50.0, corner_regularisation_m=0.001)
    s, h, d = np.array([0.2, 0.3, 0.35]), np.array([0.4, 0.8, 1.5]), 1e-5
    dudx = (tunnel_wind(w, s + d, h)[0] - tunnel_wind(w, s - d, h)[0]) / (2 * d)
    dwdh = (tunnel_wind(w, s, h + d)[1] - tunnel_wind(w, s, h - d)[1]) / (2 * d)
    assert np.abs(dudx).max() > 1.0
    assert np.allclose(dudx + dwdh, 0.0, atol=1e-4)
    curl = ((tunnel_wind(w, s + d, h)[1] - tunnel_wind(w, s - d, h)[1])
            - (tunnel_wind(w, s, h + d)[0] - tunnel_wind(w, s, h - d)[0])) / (2 * d)
    assert np.allclose(curl, 0.0, atol=1e-4)


def test_outside_the_jet_there_is_no_wind_and_no_flying():
    w = ramp()
    x, y, z = at_tunnel(w, np.array([1.5, 1.5, -0.2]), np.array([2.0, 2.0, 2.0]), np.array([0.0, 2.0, 0.0]))
    u, v, d = w.components(0.0, x, y, z)
    assert math.hypot(u[1], d[1]) < 0.01 * w.p.speed_mps and u[2] == 0.0
    assert list(w.inside(x, y, z)) == [True, False, False]
    below = at_tunnel(w, np.array([2.0]), np.array([0.2]))   # inside the ramp
    assert not w.inside(*below)[0]


def test_rotated_axis_rotates_the_field():
    a, b = ramp(), ramp(axis_heading_rad=math.radians(40.0))
    s, h = np.array([1.0, 2.7]), np.array([2.0, 1.6])
    ua, upa = tunnel_wind(a, s, h)
    ub, upb = tunnel_wind(b, s, h)
    assert np.allclose(ua, ub) and np.allclose(upa, upb)
    un, ue, _ = b.components(0.0, *at_tunnel(b, s, h))
    assert np.allclose(np.degrees(np.arctan2(-ue, -un)), 40.0)


def test_bundled_wind_file_loads_and_velocity_helper_shapes():
    cfg = load_wind_config("ojf_ramp")
    w = build_wind(cfg)
    out = velocity(w, 0.0, np.array([[0.5, 0.0, -2.5], [1.0, 0.1, -2.0]]))
    assert out.shape == (2, 3) and np.all(np.isfinite(out)) and np.all(out[:, 0] < 0)


# --- gridded ---------------------------------------------------------------------------------

def _random_grid(rng):
    xs = np.sort(rng.uniform(-1, 3, 9))
    ys = np.sort(rng.uniform(-1, 1, 6))
    zs = np.sort(rng.uniform(-3, 0, 7))
    u, v, w = (rng.normal(size=(9, 6, 7)) for _ in range(3))
    return xs, ys, zs, u, v, w


def test_npz_grid_matches_regular_grid_interpolator(tmp_path):
    rng = np.random.default_rng(3)
    xs, ys, zs, u, v, w = _random_grid(rng)
    np.savez(tmp_path / "f.npz", x=xs, y=ys, z=zs, u=u, v=v, w=w)
    field = GriddedWind(load_grid(GriddedWindParams(path=str(tmp_path / "f.npz"))))
    pts = np.stack([rng.uniform(xs[0], xs[-1], 500), rng.uniform(ys[0], ys[-1], 500),
                    rng.uniform(zs[0], zs[-1], 500)], axis=-1)
    ref = RegularGridInterpolator((xs, ys, zs), np.stack([u, v, w], -1))(pts)
    assert np.allclose(velocity(field, 0.0, pts), ref, atol=1e-12)
    assert field.inside(*pts.T).all()


def test_csv_export_with_paraview_names_and_nwu_axes(tmp_path):
    """A north-west-up export, rows shuffled: NED lookup equals the interpolated file values mapped."""
    rng = np.random.default_rng(4)
    xs, ys, zs, u, v, w = _random_grid(rng)
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    rows = np.stack([X.ravel(), Y.ravel(), Z.ravel(), u.ravel(), v.ravel(), w.ravel()], -1)
    rng.shuffle(rows)
    path = tmp_path / "export.csv"
    header = '"Points:0","Points:1","Points:2","U:0","U:1","U:2"'
    np.savetxt(path, rows, delimiter=",", header=header, comments="")
    p = GriddedWindParams(path=str(path), x_column="Points:0", y_column="Points:1", z_column="Points:2",
                          u_column="U:0", v_column="U:1", w_column="U:2", axis_map=("x", "-y", "-z"),
                          origin_ned_m=(10.0, 0.0, 0.0))
    field = GriddedWind(load_grid(p))
    file_pts = np.stack([rng.uniform(xs[0], xs[-1], 200), rng.uniform(ys[0], ys[-1], 200),
                         rng.uniform(zs[0], zs[-1], 200)], axis=-1)
    expected_file = RegularGridInterpolator((xs, ys, zs), np.stack([u, v, w], -1))(file_pts)
    ned_pts = np.stack([file_pts[:, 0] + 10.0, -file_pts[:, 1], -file_pts[:, 2]], -1)
    expected_ned = np.stack([expected_file[:, 0], -expected_file[:, 1], -expected_file[:, 2]], -1)
    assert np.allclose(velocity(field, 0.0, ned_pts), expected_ned, atol=1e-12)


def test_outside_the_grid_is_nan_and_not_inside(tmp_path):
    rng = np.random.default_rng(5)
    xs, ys, zs, u, v, w = _random_grid(rng)
    np.savez(tmp_path / "f.npz", x=xs, y=ys, z=zs, u=u, v=v, w=w)
    field = GriddedWind(load_grid(GriddedWindParams(path=str(tmp_path / "f.npz"))))
    pts = np.array([[xs[-1] + 0.1, 0.0, zs[0]], [xs[0], ys[0], zs[0]]])
    vel = velocity(field, 0.0, pts)
    assert np.isnan(vel[0]).all() and np.isfinite(vel[1]).all()
    assert list(field.inside(*pts.T)) == [False, True]
    zero = GriddedWind(field.grid, outside="zero")
    assert np.all(velocity(zero, 0.0, pts[:1]) == 0.0)


def test_scattered_points_are_resampled_when_asked(tmp_path):
    rng = np.random.default_rng(6)
    pts = rng.uniform([0, -1, -2], [2, 1, 0], size=(3000, 3))
    corners = np.array([[a, b, c] for a in (0, 2) for b in (-1, 1) for c in (-2, 0)], float)
    pts = np.vstack([corners, pts])

    def linear(p):   # a linear field is reproduced exactly by linear interpolation
        return np.stack([1 + p[:, 0], 2 - p[:, 2], 0.5 * p[:, 1]], -1)

    path = tmp_path / "scattered.csv"
    np.savetxt(path, np.hstack([pts, linear(pts)]), delimiter=",", header="x,y,z,u,v,w", comments="")
    with pytest.raises(ConfigError, match="do not form a full grid"):
        load_grid(GriddedWindParams(path=str(path)))
    field = GriddedWind(load_grid(GriddedWindParams(path=str(path), resample_spacing_m=0.25)))
    probe = rng.uniform([0.1, -0.9, -1.9], [1.9, 0.9, -0.1], size=(100, 3))
    assert np.allclose(velocity(field, 0.0, probe), linear(probe), atol=1e-9)


def _solid_block_csv(tmp_path, rng, mask: bool):
    """A full grid with a solid block (NaN velocities, or zeros marked invalid), rows shuffled."""
    xs, ys, zs, u, v, w = _random_grid(rng)
    solid = np.zeros(u.shape, dtype=bool)
    solid[3:6, 2:4, :3] = True
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    cols = [X, Y, Z] + [np.where(solid, 0.0 if mask else np.nan, c) for c in (u, v, w)]
    header = "x,y,z,u,v,w"
    if mask:
        cols.append((~solid).astype(float))
        header += ",vtkValidPointMask"
    rows = np.stack([c.ravel() for c in cols], -1)
    rng.shuffle(rows)
    path = tmp_path / ("masked.csv" if mask else "nan.csv")
    np.savetxt(path, rows, delimiter=",", header=header, comments="")
    return path, (xs, ys, zs), solid, (u, v, w)


@pytest.mark.parametrize("mask", [False, True], ids=["nan-cells", "valid-point-mask"])
def test_a_full_grid_with_solid_cells_loads_and_the_solid_is_outside(tmp_path, mask):
    rng = np.random.default_rng(8)
    path, (xs, ys, zs), solid, (u, v, w) = _solid_block_csv(tmp_path, rng, mask)
    field = GriddedWind(load_grid(GriddedWindParams(path=str(path), valid_column="vtkValidPointMask" if mask else "")))
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    nodes = (X.ravel(), Y.ravel(), Z.ravel())
    assert np.array_equal(field.inside(*nodes), ~solid.ravel())          # every node: in the flow or solid
    got = np.stack(field.components(0.0, *nodes), -1)
    assert np.allclose(got[~solid.ravel()], np.stack([u, v, w], -1)[~solid].reshape(-1, 3), atol=1e-12)
    assert np.isnan(got[solid.ravel()]).all()
    # between nodes, away from the block: the plain trilinear value (RegularGridInterpolator)
    pts = np.stack([rng.uniform(xs[0], xs[-1], 400), rng.uniform(ys[0], ys[-1], 400),
                    rng.uniform(zs[0], zs[-1], 400)], axis=-1)
    cell = [np.clip(np.searchsorted(a, pts[:, d]) - 1, 0, len(a) - 2) for d, a in enumerate((xs, ys, zs))]
    clear = ~np.any([solid[cell[0] + di, cell[1] + dj, cell[2] + dk] for di in (0, 1) for dj in (0, 1)
                     for dk in (0, 1)], axis=0)
    ref = RegularGridInterpolator((xs, ys, zs), np.stack([u, v, w], -1))(pts[clear])
    assert clear.sum() > 100 and np.allclose(velocity(field, 0.0, pts[clear]), ref, atol=1e-12)
    # a point whose cell is mostly solid is outside; the boundary runs halfway between the nodes
    mid = [0.5 * (a[i] + a[i + 1]) for a, i in ((xs, 4), (ys, 2), (zs, 1))]    # all eight corners solid
    assert not field.inside(*[np.array([c]) for c in mid])[0]
    a, b = xs[5], xs[6]                    # node 5 solid, node 6 in the flow, along x at (ys[2], zs[0])
    t = np.linspace(0.05, 0.95, 10)
    inside = field.inside(a + t * (b - a), np.full(10, ys[2]), np.full(10, zs[0]))
    assert list(inside) == list(t > 0.5)


def test_missing_points_are_not_taken_for_solid_cells(tmp_path):
    rng = np.random.default_rng(9)
    path, *_ = _solid_block_csv(tmp_path, rng, mask=False)
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:-1] + [lines[1]]) + "\n")             # one point lost, one twice
    with pytest.raises(ConfigError, match="do not form a full grid"):
        load_grid(GriddedWindParams(path=str(path)))


@pytest.mark.parametrize("content, message", [
    ("x,y,z,u,v\n0,0,0,1,1\n", "no column 'w'"),
    ("x,y,z,u,v,w\n" + "0,0,0,1,1,oops\n" * 9, "line 2: expected numbers"),
    ("x,y,z,u,v,w\n0,0,0,1,1,1\n", "needs at least 8 points"),
    ("\x00\xff\xfe garbage", "cannot read"),
])
def test_bad_csv_files_give_one_line(tmp_path, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content, encoding="latin-1")
    with pytest.raises(ConfigError) as err:
        load_grid(GriddedWindParams(path=str(path)))
    assert message in str(err.value) and "\n" not in str(err.value)


def test_wind_file_errors_are_collected(tmp_path):
    f = tmp_path / "w.yaml"
    f.write_text("type: grid\nojf_ramp:\n  speed_mps: -3\n  ramp_angel_deg: 30\ngrid:\n  axis_map: [x, x, z]\n")
    with pytest.raises(ConfigError) as err:
        load_wind_config(f)
    text = str(err.value)
    assert "ojf_ramp.speed_mps" in text and "did you mean ramp_angle_deg" in text
    assert "grid.axis_map" in text and "grid.path" in text


def test_grid_wind_file_resolves_paths_relative_to_itself(tmp_path):
    rng = np.random.default_rng(7)
    xs, ys, zs, u, v, w = _random_grid(rng)
    (tmp_path / "cfd").mkdir()
    np.savez(tmp_path / "cfd" / "f.npz", x=xs, y=ys, z=zs, u=u, v=v, w=w)
    f = tmp_path / "w.yaml"
    f.write_text("type: grid\ngrid:\n  path: cfd/f.npz\n")
    field = build_wind(load_wind_config(f))
    assert np.isfinite(field.components(0.0, np.array([xs[1]]), np.array([ys[1]]), np.array([zs[1]]))[0]).all()


# --- turbulence ------------------------------------------------------------------------------

class _Steady:
    def components(self, t, x, y, z):
        return np.full(np.shape(x), -10.0), np.zeros(np.shape(x)), np.full(np.shape(x), -1.0)

    def inside(self, x, y, z):
        return np.ones(np.shape(x), bool)


def _series(params, n=200, seconds=40.0, dt=0.01, seed=1):
    w = TurbulentWind(_Steady(), params, n, seed)
    zeros = np.zeros(n)
    return np.array([np.stack(w.components(k * dt, zeros, zeros, zeros)) for k in range(int(seconds / dt))])


def test_turbulence_has_the_configured_intensity_and_is_seeded():
    p = TurbulenceParams(intensity=0.05, length_scale_m=1.0)
    a = _series(p)
    speed = math.hypot(10.0, 1.0)
    std = a[500:].std(axis=0).mean(axis=-1)       # per axis, averaged over aircraft
    assert np.allclose(std, 0.05 * speed, rtol=0.1)
    assert np.array_equal(a, _series(p)) and not np.array_equal(a, _series(p, seed=2))


def _correlation(a, lag):
    a = a - a.mean(axis=0)
    return float((a[lag:] * a[:-lag]).mean() / (a * a).mean())


def test_dryden_turbulence_has_first_order_along_and_second_order_across_the_wind():
    """Mean wind from the north (slightly up): along it the correlation is exp(-tau/T); across it
    (east) and vertically it is (1 - tau/2T) exp(-tau/T), negative beyond 2T; OU never is."""
    p = TurbulenceParams(intensity=0.05, length_scale_m=1.0)
    a = _series(p, n=300, seconds=60.0)[500:]
    speed = math.hypot(10.0, 1.0)
    lag = int(round(3.0 * (1.0 / speed) / 0.01))               # 3 T
    along, across = a[:, 0, :], a[:, 1, :]
    assert np.allclose(a.std(axis=0).mean(axis=-1), 0.05 * speed, rtol=0.1)
    assert _correlation(along, lag) == pytest.approx(math.exp(-3.0), abs=0.02)
    assert _correlation(across, lag) == pytest.approx(-0.5 * math.exp(-3.0), abs=0.015)
    ou = _series(TurbulenceParams(intensity=0.05, length_scale_m=1.0, spectrum="gauss_markov"), n=300,
                 seconds=60.0)[500:]
    assert _correlation(ou[:, 1, :], lag) == pytest.approx(math.exp(-3.0), abs=0.02)


def test_gusts_arrive_at_the_configured_rate():
    p = TurbulenceParams(gust_rate_per_min=6.0, gust_vertical_mps=1.0, gust_along_wind_mps=0.0, gust_duration_s=1.0)
    a = _series(p, n=100, seconds=60.0, dt=0.02)
    up = -(a[:, 2, :] + 1.0)
    starts = ((np.abs(up[1:]) > 1e-9) & (np.abs(up[:-1]) <= 1e-9)).sum(axis=0)
    assert 4.0 < starts.mean() < 7.0          # 6 per minute, minus the gust time itself
    assert np.abs(up).max() == pytest.approx(1.0, abs=0.01)
