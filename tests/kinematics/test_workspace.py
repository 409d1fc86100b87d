"""Workspace: K1 density map, K2 liver coverage, K3 convex-hull check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrlab.kinematics import forward, load_geometry
from mrlab.kinematics.workspace import (
    Liver,
    default_arch_angles,
    hull_check,
    liver_coverage,
    reachable_points,
    workspace_map,
)

G = load_geometry()


@pytest.fixture(scope="module")
def coarse_map():
    # 3 mm voxels with a 1.2 mm stroke step: the same spacing ratio as 1 mm / 0.4 mm
    return workspace_map(voxel_m=3e-3, q_step_m=1.2e-3)


def test_density_is_log_of_count_over_max_and_peaks_at_the_pivot(coarse_map):
    m = coarse_map
    ld = m.log_density
    assert ld.max() == 0.0 and (ld <= 0).all()
    np.testing.assert_allclose(np.exp(ld) * m.counts.max(), m.counts, rtol=1e-12)
    assert m.counts.sum() == m.samples
    # every configuration at zero insertion sits at its arch angle's pivot voxel
    top = m.centers()[np.argmax(m.counts)]
    pivots = forward(0.05, 0.05, phi_a_rad=default_arch_angles()).pivot_m
    assert np.min(np.linalg.norm(pivots - top, axis=1)) < m.voxel_m


def test_map_does_not_depend_on_the_thread_count(coarse_map):
    one = workspace_map(voxel_m=3e-3, q_step_m=1.2e-3, workers=1)
    np.testing.assert_array_equal(one.ijk, coarse_map.ijk)
    np.testing.assert_array_equal(one.counts, coarse_map.counts)


def test_map_contains_fk_tips_and_not_far_points(coarse_map):
    rng = np.random.default_rng(1)
    q1, q2 = rng.uniform(G.stroke_min_m, G.stroke_max_m, (2, 2000))
    tips = forward(q1, q2, insertion_m=rng.uniform(0, G.needle_length_m, 2000)).tip_m
    # Random tips fall between grid samples: a voxel can be missed where the grid only
    # grazes it (a tip < 1 voxel from the pivot, the stroke-box edge), < 1 % of tips.
    assert coarse_map.contains(tips).mean() > 0.99
    grid = forward(G.stroke_min_m + 1.2e-3 * np.arange(10), 0.05, insertion_m=0.06).tip_m
    assert coarse_map.contains(grid).all()  # the grid's own tips, always
    far = tips + np.array([0.0, 0.0, 0.5])
    assert not coarse_map.contains(far).any()


def test_map_agrees_with_the_exact_ik_membership(coarse_map):
    # The map marks a voxel if any sampled tip falls in it; IK tests the voxel centre.
    # Liver-sized region 1-12 cm below the pivot (near the pivot the depth steps of one
    # voxel graze voxels, see above).
    pivot = forward(0.05, 0.05).pivot_m
    pts = Liver(depth_m=0.10).voxels(pivot - [0, 0, 0.10], 3e-3)
    pts = pts[np.linalg.norm(pts - pivot, axis=1) > 0.01]
    exact = np.zeros(len(pts), bool)
    for a in coarse_map.arch_angles_rad:
        exact |= reachable_points(pts, a)
    in_map = coarse_map.contains(pts)
    assert (exact & ~in_map).mean() < 0.002  # sampling holes: none to speak of
    assert (in_map & ~exact).mean() < 0.06  # boundary voxels only partly inside
    assert abs(in_map.mean() - exact.mean()) < 0.06


def test_k2_liver_coverage_lies_in_the_papers_range():
    # K2: 33.3-50 % with the paper's three arch positions (Fig. 3). The paper gives a
    # range, so that range is the tolerance; 3 mm voxels change the fraction by < 0.5 %.
    cov = liver_coverage(arch_angles_rad=default_arch_angles(), voxel_m=3e-3)
    assert 0.333 <= cov.fraction <= 0.50
    # a single arch position does not reach the range: the check discriminates
    assert not 0.333 <= cov.per_arch[1] <= 0.50
    fine = liver_coverage(arch_angles_rad=[0.0], voxel_m=2e-3)
    assert fine.per_arch[0] == pytest.approx(cov.per_arch[1], abs=0.005)


def test_liver_and_arch_arguments_are_validated():
    with pytest.raises(ValueError, match="'ap_m' must be > 0"):
        Liver(ap_m=-1.0)
    with pytest.raises(ValueError, match="within \\+-20.0 deg"):
        liver_coverage(arch_angles_rad=[math.radians(30)], voxel_m=5e-3)
    with pytest.raises(ValueError, match="voxel_m must be > 0"):
        workspace_map(voxel_m=0.0)
    lv = Liver()
    pts = lv.voxels(np.zeros(3), 2e-3)
    volume = len(pts) * 8e-9
    assert volume == pytest.approx(math.pi / 6 * 0.145 * 0.185 * 0.155, rel=0.01)


def test_k3_measured_poses_inside_and_outside_the_hull():
    rng = np.random.default_rng(2)
    q1, q2 = rng.uniform(G.stroke_min_m + 0.005, G.stroke_max_m - 0.005, (2, 10))
    fk = forward(q1, q2)
    inside = hull_check(fk.theta_rad, fk.phi_rad)
    assert inside.all_inside and inside.points_m.shape == (10, 3)
    outside = hull_check([0.0, math.pi / 2], [math.radians(70), math.radians(65)])
    assert not outside.inside.any() and (outside.margin_m < 0).all()
    with pytest.raises(ValueError, match="needle_m"):
        hull_check(0.0, 0.1, needle_m=0.5)


def test_reachable_points_at_a_rotated_arch():
    fk = forward([0.02, 0.09], [0.07, 0.03], phi_a_rad=0.3, insertion_m=0.08)
    assert reachable_points(fk.tip_m, 0.3).all()
    # the same points are not all reachable with the arch at the other end
    beyond = fk.pivot_m + 0.2 * fk.needle_dir  # deeper than the needle
    assert not reachable_points(beyond, 0.3).any()
