"""Cloud preparation: voxel thinning, floater removal, PCA normals."""

from __future__ import annotations

import numpy as np

from rgbgrasp_task.point_cloud import (
    estimate_normals,
    radius_inlier_mask,
    voxel_downsample,
)


def test_voxel_downsample_keeps_one_mean_point_per_voxel():
    points = np.array([[0.001, 0.001, 0.001], [0.002, 0.002, 0.002], [0.011, 0.0, 0.0]])
    thinned, _ = voxel_downsample(points, 0.01)
    assert len(thinned) == 2
    np.testing.assert_allclose(sorted(thinned[:, 0]), [0.0015, 0.011])


def test_radius_inliers_drop_floaters_and_keep_surfaces(rng):
    plane = np.column_stack([rng.uniform(0, 0.1, 3000), rng.uniform(0, 0.1, 3000), np.zeros(3000)])
    floaters = rng.uniform([0, 0, 0.05], [0.1, 0.1, 0.15], size=(30, 3))
    mask = radius_inlier_mask(np.concatenate([plane, floaters]), radius=0.01, min_neighbors=4)
    assert mask[:3000].mean() > 0.999
    assert mask[3000:].sum() == 0


def test_normals_of_a_noisy_plane_point_up(rng):
    plane = np.column_stack(
        [rng.uniform(0, 0.1, 4000), rng.uniform(0, 0.1, 4000), rng.normal(0, 0.0005, 4000)]
    )
    normals, planarity = estimate_normals(plane, k=16)
    assert np.all(normals[:, 2] >= 0)
    assert np.median(normals[:, 2]) > 0.99
    assert np.median(planarity) > 0.9


def test_normals_of_a_sphere_are_radial_and_subset_matches_full(rng):
    d = rng.normal(size=(5000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    sphere = 0.04 * d
    normals, _ = estimate_normals(sphere, k=12)
    alignment = np.abs(np.einsum("ij,ij->i", normals, d))
    assert np.quantile(alignment, 0.05) > 0.98
    subset = np.array([3, 10, 4000])
    sub_normals, _ = estimate_normals(sphere, k=12, indices=subset)
    np.testing.assert_allclose(sub_normals, normals[subset])


def test_voxel_downsample_of_nothing_is_nothing():
    thinned, normals = voxel_downsample(np.zeros((0, 3)), 0.01)
    assert thinned.shape == (0, 3) and normals is None
