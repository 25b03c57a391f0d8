"""Measurement and document helpers of sph_taichi.analysis (no simulation)."""
import math

import numpy as np
import pytest

from sph_taichi.analysis import (column_height, front_error, height_error, nearest_neighbours, replace_section,
                                 write_doc_section)


def test_front_error_finds_a_pure_time_shift():
    a, g = 0.146, 9.81
    table = {"T_n_t_sqrt_g_over_a": np.array([1.0, 2.0, 3.0]), "Z_x_over_a": np.array([1.5, 2.5, 3.5])}
    t = np.linspace(0.0, 0.4, 81)
    T = t * math.sqrt(2 * g / a)
    res = front_error(t, (T + 0.5 + 0.2) * a, a, g, table=table)  # Z = T + 0.5, 0.2 ahead
    assert res["rms"] > 0.03
    assert res["rms_shifted"] < 1e-3
    assert res["shift"] == pytest.approx(0.2, abs=0.01)


def test_height_error_over_the_table_points_up_to_tau_max():
    a, g = 0.146, 9.81
    table = {"tau_t_sqrt_g_over_a": np.array([0.5, 1.0, 2.0, 3.0]), "H_eta_over_n2a": np.array([0.9, 0.8, 0.5, 0.3])}
    t = np.linspace(0.0, 0.4, 4001)
    tau = t * math.sqrt(g / a)
    heights = 2 * a * np.interp(tau, table["tau_t_sqrt_g_over_a"], table["H_eta_over_n2a"])
    heights[tau > 2.5] += 2 * a * 0.2  # beyond tau_max: ignored
    res = height_error(t, heights + 2 * a * 0.01, a, g, table=table)
    assert res["max_abs"] == pytest.approx(0.01, abs=1e-3)
    assert list(res["tau_ref"]) == [0.5, 1.0, 2.0]


def test_doc_sections_are_replaced_in_place_and_appended_when_missing(tmp_path):
    doc = tmp_path / "docs" / "v.md"
    write_doc_section(doc, "b", "B one", intro="# Title\n\n<!-- a:begin -->\n<!-- a:end -->\n")
    write_doc_section(doc, "a", "A one")
    write_doc_section(doc, "b", "B two\n")
    text = doc.read_text()
    assert text == "# Title\n\n<!-- a:begin -->\nA one\n<!-- a:end -->\n\n<!-- b:begin -->\nB two\n<!-- b:end -->\n"
    with pytest.raises(ValueError):
        replace_section("<!-- c:begin -->\n", "c", "x")


def test_column_height_can_leave_out_drops_above_the_column():
    dx = 0.01
    ys = np.r_[np.arange(20) * dx + dx / 2, 0.4, 0.41]  # column to 0.2, two drops at 0.4
    snap = {"x": np.c_[np.full(ys.size, dx / 2), ys], "kind": np.zeros(ys.size, int)}
    assert column_height(snap, dx) == pytest.approx(0.41 + dx / 2)
    assert column_height(snap, dx, max_gap=3) == pytest.approx(0.2)
    snap["x"][:, 1] += 0.1  # nothing on the floor
    assert column_height(snap, dx, max_gap=3) == 0.0


@pytest.mark.parametrize("dim", [2, 3])
def test_nearest_neighbours_match_brute_force(dim):
    rng = np.random.default_rng(1)
    x = rng.random((400, dim))
    x[7] = x[3]  # a coincident pair
    dist, idx = nearest_neighbours(x, cell=0.2)
    d2 = np.sum((x[:, None] - x[None]) ** 2, axis=2)
    np.fill_diagonal(d2, np.inf)
    ref = np.sqrt(d2.min(axis=1))
    close = ref < 0.2  # the cell search finds everything within one cell size
    assert np.allclose(dist[close], ref[close])
    assert np.allclose(np.sqrt(d2[np.arange(400), idx])[close], ref[close])
    assert dist[3] == 0.0 and idx[3] == 7


def test_air_in_water_is_near_0_at_a_sharp_interface_and_1_for_air_between_the_waters_particles():
    """Two lattices (dx 0.01, h 1.3 dx) meeting at y = 0.15: the air barely reaches the water's bulk. The same
    water with a lattice of air shifted by half a dx in each axis through its lower half: the air's share of
    the bulk's support equals the water's. A quarter of that air gives a quarter; walls and air of another
    phase index do not count."""
    from sph_taichi.analysis import air_in_water

    dx, h = 0.01, 0.013
    grid = np.array([((i + 0.5) * dx, (j + 0.5) * dx) for i in range(30) for j in range(30)])
    phase = (grid[:, 1] > 0.15).astype(int)
    vol = np.full(len(grid), dx * dx)
    sharp = air_in_water(grid, vol, phase, np.zeros(len(grid), int), h)
    assert 0 <= sharp < 0.005
    between = grid[grid[:, 1] < 0.15] + dx / 2
    x = np.vstack([grid, between])
    ph = np.r_[phase, np.ones(len(between), int)]
    full = air_in_water(x, np.full(len(x), dx * dx), ph, np.zeros(len(x), int), h)
    assert abs(full - 1.0) < 0.02
    quarter = air_in_water(x, np.r_[vol, np.full(len(between), dx * dx / 4)], ph, np.zeros(len(x), int), h)
    assert abs(quarter - (full - sharp) / 4 - sharp) < 0.01
    assert air_in_water(x, np.full(len(x), dx * dx), ph, np.r_[np.zeros(len(grid), int),
                                                                 np.ones(len(between), int)], h) == sharp
    assert air_in_water(x, np.full(len(x), dx * dx), np.r_[phase * 2, np.full(len(between), 2)],
                        np.zeros(len(x), int), h, air=1) == 0.0
