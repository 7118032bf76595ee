"""Tests of the procedural object set, user-mesh loading and the MuJoCo object bodies.

The set fixtures use the real decomposition cache (`$RGBGRASP_CACHE`), so only the first run on
a machine pays for CoACD (a few seconds); the cache test uses its own empty folder.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402

import coacd  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import trimesh  # noqa: E402

from rgbgrasp_env import objects as objects_module  # noqa: E402
from rgbgrasp_env.materials import sample_material  # noqa: E402
from rgbgrasp_env.objects import (  # noqa: E402
    COLLISION_GEOM_GROUP,
    DEFAULT_FIT_SIZE_M,
    DEFAULT_PER_FAMILY,
    FAMILIES,
    GRIPPER_MAX_OPENING_M,
    MASS_RANGE_KG,
    TEXTURE_TILE_M,
    MeshLoadError,
    ObjectMesh,
    add_object_body,
    convex_decomposition,
    load_mesh_folder,
    procedural_object_set,
)


@pytest.fixture(scope="module")
def test_set() -> list[ObjectMesh]:
    return procedural_object_set("test")


@pytest.fixture(scope="module")
def train_subset() -> list[ObjectMesh]:
    return procedural_object_set("train", per_family=2)


def _plane_distance(part: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Signed distance bound of points to a convex part: > 0 outside, <= 0 inside (metres)."""
    offsets = points[:, None, :] - part.triangles[None, :, 0, :]
    return np.max(np.einsum("pfk,fk->pf", offsets, part.face_normals), axis=1)


def _mesh_signature(obj: ObjectMesh) -> bytes:
    return np.round(obj.visual.vertices, 9).tobytes() + obj.visual.faces.tobytes()


# ---------------------------------------------------------------------------------------------
# The procedural set


def test_every_family_present_with_the_split_sizes(test_set, train_subset):
    for objs, per_family in ((test_set, DEFAULT_PER_FAMILY["test"]), (train_subset, 2)):
        families = [o.family for o in objs]
        assert sorted(set(families)) == sorted(FAMILIES)
        assert all(families.count(f) == per_family for f in FAMILIES)
    assert len(FAMILIES) >= 8
    names = [o.name for o in test_set + train_subset]
    assert len(set(names)) == len(names)


def test_same_seed_same_meshes_and_other_seed_other_meshes(test_set):
    again = procedural_object_set("test")
    for a, b in zip(test_set, again, strict=True):
        assert a.name == b.name
        np.testing.assert_array_equal(a.visual.vertices, b.visual.vertices)
        np.testing.assert_array_equal(a.visual.faces, b.visual.faces)
        np.testing.assert_array_equal(a.visual.visual.uv, b.visual.visual.uv)
        assert len(a.collision_parts) == len(b.collision_parts)
        for pa, pb in zip(a.collision_parts, b.collision_parts, strict=True):
            np.testing.assert_allclose(pa.vertices, pb.vertices, atol=1e-12)
        assert a.mass == b.mass
    other = procedural_object_set("test", seed=1, families=("box", "prism"))
    mine = [o for o in test_set if o.family in ("box", "prism")]
    assert all(_mesh_signature(a) != _mesh_signature(b) for a, b in zip(mine, other, strict=True))


def test_fewer_objects_leave_the_others_unchanged(test_set):
    first = procedural_object_set("test", per_family=1, families=("bottle",))
    np.testing.assert_array_equal(
        first[0].visual.vertices,
        next(o for o in test_set if o.name == "test_bottle_00").visual.vertices,
    )


def test_train_and_test_splits_are_disjoint(test_set, train_subset):
    train = {_mesh_signature(o) for o in train_subset}
    assert not any(_mesh_signature(o) in train for o in test_set)
    # not merely different bytes: the dimensions differ by more than rounding
    for family in FAMILIES:
        tr = np.array([o.extents for o in train_subset if o.family == family])
        te = np.array([o.extents for o in test_set if o.family == family])
        gaps = np.abs(tr[:, None, :] - te[None, :, :]).max(axis=-1)
        assert gaps.min() > 1e-4, family


def test_unknown_split_and_family_raise():
    with pytest.raises(ValueError, match="split"):
        procedural_object_set("validation")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="family"):
        procedural_object_set("test", families=("teapot",))


def test_object_frame_convention(test_set, train_subset):
    for o in test_set + train_subset:
        lo, hi = o.visual.bounds
        assert abs(lo[2]) < 1e-9, o.name  # resting face at z = 0
        np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-9, err_msg=o.name)
        parts_lo = np.min([p.bounds[0] for p in o.collision_parts], axis=0)
        assert abs(parts_lo[2]) < 1e-3, o.name  # collision rests on the same plane


def test_sizes_fit_the_gripper(test_set, train_subset):
    objs = test_set + train_subset
    widths = np.array([o.graspable_width for o in objs])
    heights = np.array([o.extents[2] for o in objs])
    fits = (widths >= 0.02) & (widths <= 0.07)
    assert fits.mean() >= 0.8, [o.name for o, f in zip(objs, fits, strict=True) if not f]
    assert np.all(widths < 0.10)
    assert np.all(widths[[o.family != "bowl" for o in objs]] < GRIPPER_MAX_OPENING_M)
    assert np.all((heights >= 0.02) & (heights <= 0.15))
    assert heights.max() > 0.10 and heights.min() < 0.05  # a real spread, not one size


def test_masses_are_realistic(test_set, train_subset):
    for o in test_set + train_subset:
        assert MASS_RANGE_KG[0] - 1e-12 <= o.mass <= MASS_RANGE_KG[1] + 1e-12, o.name
        density = o.mass / o.collision_volume
        assert 300.0 < density < 20000.0, o.name


def test_collision_parts_are_convex_and_cover_the_visual_mesh(test_set):
    for o in test_set:
        for part in o.collision_parts:
            assert part.is_watertight and part.is_convex and part.volume > 0, o.name
        points, _ = trimesh.sample.sample_surface(o.visual, 400, seed=0)
        dist = np.min([_plane_distance(p, points) for p in o.collision_parts], axis=0)
        assert np.quantile(dist, 0.98) < 0.003, (o.name, dist.max())
        # and not much more than the object: the hulls stay close to the surface
        hull_ratio = o.collision_volume / o.visual.convex_hull.volume
        assert hull_ratio < 1.3, (o.name, hull_ratio)


def test_convex_families_collide_exactly(test_set):
    for o in test_set:
        if o.family in ("box", "cylinder", "ellipsoid", "prism", "irregular"):
            assert len(o.collision_parts) == 1
            assert o.collision_parts[0].volume == pytest.approx(o.visual.volume, rel=1e-6)
        if o.family in ("bottle", "compound"):  # exact pieces, no overlap
            assert len(o.collision_parts) > 1
            assert o.collision_volume == pytest.approx(o.visual.volume, rel=0.02), o.name


def test_cups_and_bowls_are_decomposed_and_stay_open(test_set):
    concave = [o for o in test_set if o.family in ("cup", "bowl")]
    assert len(concave) == 4
    for o in concave:
        assert 1 < len(o.collision_parts) <= 8, o.name
        # a point in the cavity, 60% up the axis, must be free: a single hull would fill it
        cavity = np.array([[0.0, 0.0, 0.6 * o.extents[2]]])
        clearance = min(_plane_distance(p, cavity)[0] for p in o.collision_parts)
        assert clearance > 0.005, (o.name, clearance)
        assert o.upright_stable


def test_upright_stability_flags(test_set):
    for o in test_set:
        if o.family in ("box", "cylinder", "bottle", "cup", "bowl", "prism"):
            assert o.upright_stable, o.name
    ball = trimesh.creation.uv_sphere(radius=0.03)
    ball_parts = [ball.convex_hull]
    objects_module._recentre(ball_parts, ball.bounds)
    assert not objects_module._rests_upright(ball_parts)


def test_texture_coordinates_follow_the_surface(test_set):
    box = next(o for o in test_set if o.family == "box")
    uv = box.visual.visual.uv
    assert uv.shape == (len(box.visual.vertices), 2) and np.all(np.isfinite(uv))
    # box projection: a face's UVs are its two in-plane coordinates in TEXTURE_TILE_M units
    normals = box.visual.vertex_normals
    axis = np.argmax(np.abs(normals), axis=1)
    assert np.allclose(np.abs(normals).max(axis=1), 1.0)  # flat faces keep axis normals
    keep = np.array([[1, 2], [0, 2], [0, 1]])[axis]
    expected = np.take_along_axis(box.visual.vertices, keep, axis=1) / TEXTURE_TILE_M
    np.testing.assert_allclose(uv, expected, atol=1e-12)
    # the top face spans its size: about half a texture tile for a 5 cm face
    top = np.flatnonzero(axis == 2)
    np.testing.assert_allclose(np.ptp(uv[top], axis=0), box.extents[:2] / TEXTURE_TILE_M)


def test_decomposition_cache(tmp_path, monkeypatch):
    cup = objects_module._revolved(
        [(0, 0), (0.03, 0), (0.034, 0.08), (0.030, 0.08), (0.026, 0.006), (0, 0.006)], sections=8
    )
    first = convex_decomposition(cup, cache=tmp_path)
    assert len(list((tmp_path / "coacd").glob("*.npz"))) == 1

    def fail(*args, **kwargs):
        raise AssertionError("CoACD ran although the result was cached")

    monkeypatch.setattr(coacd, "run_coacd", fail)
    second = convex_decomposition(cup, cache=tmp_path)
    assert len(first) == len(second) > 1
    for a, b in zip(first, second, strict=True):
        np.testing.assert_allclose(a.vertices, b.vertices)
    monkeypatch.setenv("RGBGRASP_CACHE", str(tmp_path))
    assert objects_module.cache_dir() == tmp_path
    assert len(convex_decomposition(cup)) == len(first)


# ---------------------------------------------------------------------------------------------
# User meshes


def _write_user_meshes(folder: Path) -> None:
    box = trimesh.creation.box(extents=[2.0, 3.0, 4.0])  # arbitrary units, off-centre
    box.apply_translation([10.0, -5.0, 3.0])
    box.export(folder / "block.obj")
    cup = objects_module._revolved(
        [(0, 0), (3.0, 0), (3.4, 8.0), (3.0, 8.0), (2.6, 0.6), (0, 0.6)], sections=8
    )
    cup.export(folder / "mug.stl")
    (folder / "notes.txt").write_text("not a mesh, and not a mesh suffix either")


def test_load_mesh_folder_rescales_recentres_and_decomposes(tmp_path):
    _write_user_meshes(tmp_path)
    block, mug = load_mesh_folder(tmp_path, target_size=0.05, fit="narrow")
    assert (block.name, mug.name) == ("user_block", "user_mug")
    assert block.family == mug.family == "user"
    np.testing.assert_allclose(block.extents, [0.05, 0.075, 0.10], atol=1e-9)
    assert block.graspable_width == pytest.approx(0.05)
    lo, hi = block.visual.bounds
    np.testing.assert_allclose([*(lo[:2] + hi[:2]) / 2, lo[2]], 0.0, atol=1e-9)
    assert len(block.collision_parts) == 1
    assert len(mug.collision_parts) > 1  # concave: decomposed
    assert mug.graspable_width == pytest.approx(0.05, rel=0.02)
    longest = load_mesh_folder(tmp_path, target_size=0.08, fit="longest")
    assert longest[0].extents.max() == pytest.approx(0.08)
    assert longest[1].extents.max() == pytest.approx(0.08)


def test_load_mesh_folder_fits(tmp_path):
    """The default fit is "longest" at 6.5 cm; "metres" keeps the file's size."""
    trimesh.creation.box(extents=[0.02, 0.005, 0.04]).export(tmp_path / "domino.stl")
    (default,) = load_mesh_folder(tmp_path)
    np.testing.assert_allclose(default.extents, [0.0325, 0.008125, 0.065], atol=1e-9)
    assert DEFAULT_FIT_SIZE_M["longest"] == 0.065
    (kept,) = load_mesh_folder(tmp_path, fit="metres")
    np.testing.assert_allclose(kept.extents, [0.02, 0.005, 0.04], atol=1e-9)
    (narrow,) = load_mesh_folder(tmp_path, fit="narrow")
    np.testing.assert_allclose(narrow.extents, [0.2, 0.05, 0.4], atol=1e-9)
    with pytest.raises(ValueError, match="no target_size"):
        load_mesh_folder(tmp_path, fit="metres", target_size=0.1)
    with pytest.raises(ValueError, match="unknown fit"):
        load_mesh_folder(tmp_path, fit="inches")


@pytest.mark.parametrize(
    ("filename", "content"),
    [
        ("empty.obj", ""),
        ("garbage.stl", "this is not an stl file\n"),
        ("flat.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n"),
    ],
)
def test_load_mesh_folder_names_the_broken_file(tmp_path, filename, content):
    trimesh.creation.box(extents=[1, 1, 1]).export(tmp_path / "good.obj")
    (tmp_path / filename).write_text(content)
    with pytest.raises(MeshLoadError, match=filename):
        load_mesh_folder(tmp_path)


def test_load_mesh_folder_without_meshes(tmp_path):
    with pytest.raises(MeshLoadError, match="no .obj"):
        load_mesh_folder(tmp_path)
    with pytest.raises(FileNotFoundError):
        load_mesh_folder(tmp_path / "missing")
    assert issubclass(MeshLoadError, ValueError)


# ---------------------------------------------------------------------------------------------
# MuJoCo bodies


def _floor_spec() -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.0, 1.0, 0.01])
    spec.worldbody.add_light(pos=[0.0, 0.0, 1.5], dir=[0.0, 0.0, -1.0], castshadow=False)
    return spec


def test_add_object_body_builds_a_body_that_comes_to_rest(test_set):
    spec = _floor_spec()
    rng = np.random.default_rng(0)
    chosen = [o for o in test_set if o.name in ("test_box_00", "test_cup_00", "test_bottle_01")]
    kinds = ["diffuse", "transparent", "specular"]
    tilt = np.array([np.cos(0.1), np.sin(0.1), 0.0, 0.0])  # 11.5 degrees about x
    for i, (obj, kind) in enumerate(zip(chosen, kinds, strict=True)):
        body = add_object_body(
            spec,
            obj.name,
            obj,
            sample_material(kind, rng),
            pos=[0.15 * i, 0.0, 0.03],
            quat_wxyz=tilt,
        )
        assert isinstance(body, mujoco.MjsBody)
    model = spec.compile()
    data = mujoco.MjData(model)

    for obj, kind in zip(chosen, kinds, strict=True):
        body = model.body(obj.name)
        assert model.body_mass[body.id] == pytest.approx(obj.mass, rel=1e-6)
        assert model.jnt_type[model.joint(f"{obj.name}_joint").id] == mujoco.mjtJoint.mjJNT_FREE
        vis = model.geom(f"{obj.name}_visual")
        assert vis.group[0] == (2 if kind == "transparent" else 1)
        assert vis.contype[0] == vis.conaffinity[0] == 0
        mesh_id = model.geom_dataid[vis.id]
        assert model.mesh_texcoordnum[mesh_id] > 0  # UVs reached MuJoCo
        geoms = np.flatnonzero(model.geom_bodyid == body.id)
        collision = [g for g in geoms if g != vis.id]
        assert len(collision) == len(obj.collision_parts)
        assert np.all(model.geom_group[collision] == COLLISION_GEOM_GROUP)
        assert np.all(model.geom_condim[collision] == 4)
        assert np.all(model.geom_friction[collision][:, 0] == pytest.approx(1.0))

    for _ in range(1500):  # 3 s
        mujoco.mj_step(model, data)
    assert np.abs(data.qvel).max() < 0.02
    for obj in chosen:
        z = data.xpos[model.body(obj.name).id][2]
        up = data.xmat[model.body(obj.name).id].reshape(3, 3)[:, 2]
        assert abs(z) < 0.003, (obj.name, z)  # back on its resting face, no deep penetration
        assert up[2] > 0.999, obj.name


def test_textured_object_shows_its_texture():
    obj = procedural_object_set("test", per_family=1, families=("box",))[0]
    rng = np.random.default_rng(3)
    textured = sample_material("diffuse", rng)
    plain = type(textured)(
        kind="diffuse", rgba=(0.6, 0.6, 0.6, 1.0), specular=0.0, shininess=0.0, reflectance=0.0
    )
    images = []
    for name, material in (("textured", textured), ("plain", plain)):
        spec = _floor_spec()
        add_object_body(spec, name, obj, material, pos=[0.0, 0.0, 0.0])
        spec.worldbody.add_camera(
            name="top", pos=[0.0, 0.0, 0.4], quat=[1.0, 0.0, 0.0, 0.0], fovy=20
        )
        model = spec.compile()
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        with mujoco.Renderer(model, 96, 96) as renderer:
            renderer.update_scene(data, camera="top")
            images.append(renderer.render().astype(float))
    centre = slice(40, 56)  # the box's top face fills the image centre
    assert images[0][centre, centre].std() > 10.0
    assert images[1][centre, centre].std() < 2.0
