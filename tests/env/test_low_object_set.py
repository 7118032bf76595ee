"""The low object set (lids, coasters, dominoes, flat stones, 5 to 20 mm tall as they rest): its
own seeds and names, beside the procedural splits, which it leaves as they were."""

from __future__ import annotations

import numpy as np
import pytest

from rgbgrasp_env.objects import (
    BUILT_IN_OBJECT_SETS,
    LOW_FAMILIES,
    LOW_HEIGHT_RANGE_M,
    LOW_PER_FAMILY,
    built_in_object_set,
    low_object_set,
    procedural_object_set,
)


@pytest.fixture(scope="module")
def low():
    return low_object_set()


def test_every_low_object_is_low_and_fits_the_hand(low):
    assert len(low) == len(LOW_FAMILIES) * LOW_PER_FAMILY
    assert {o.family for o in low} == set(LOW_FAMILIES)
    lo, hi = LOW_HEIGHT_RANGE_M
    for o in low:
        height = o.extents[2]  # the thinnest extent: they rest on a face
        assert lo <= height <= hi, o.name
        assert height == pytest.approx(min(o.extents))
        assert o.graspable_width < 0.072, o.name  # the 80 mm opening less the clearances
        assert len(o.collision_parts) == 1  # convex
        assert o.upright_stable


def test_the_low_set_is_drawn_from_its_own_seeds(low):
    again = low_object_set()
    assert [o.name for o in again] == [o.name for o in low]
    for a, b in zip(low, again, strict=True):
        np.testing.assert_array_equal(a.visual.vertices, b.visual.vertices)
    # Fewer families leave the others as they were.
    discs = low_object_set(families=("disc",))
    np.testing.assert_array_equal(
        discs[0].visual.vertices, next(o for o in low if o.name == "low_disc_00").visual.vertices
    )
    test = procedural_object_set("test")
    assert not {o.name for o in test} & {o.name for o in low}


def test_the_named_sets(low):
    assert set(BUILT_IN_OBJECT_SETS) == {"train", "test", "low", "test+low"}
    mixed = built_in_object_set("test+low")
    test = procedural_object_set("test")
    assert [o.name for o in mixed] == [o.name for o in test] + [o.name for o in low]
    with pytest.raises(ValueError, match="test\\+low"):
        built_in_object_set("lowest")


def test_the_env_takes_the_low_sets_by_name():
    import gymnasium as gym

    import rgbgrasp_env  # noqa: F401

    env = gym.make("RGBGrasp/Pile-v1", object_set="low", num_objects=3, num_views=1,
                   image_size=(48, 64))  # fmt: skip
    env.reset(seed=0)
    names = [o.mesh.name for o in env.unwrapped.world.objects]
    assert names and all(n.startswith("low_") for n in names)
    env.close()


def test_a_set_name_that_is_no_set_nor_folder_names_the_sets():
    from rgbgrasp_env.clutter_removal_env import check_env_arguments

    with pytest.raises(FileNotFoundError, match="lowest does not exist .*low \\| test\\+low"):
        check_env_arguments(object_set="lowest")
