"""The view guard: views without structure beyond pixel noise (black, uniform, shading, noise
of any level) are refused before a fit, and the environment's real views never are."""

from __future__ import annotations

import numpy as np
import pytest

from rgbgrasp_agent.reconstruction.view_check import (
    FEATURELESS,
    STRUCTURE_Z,
    structure_score,
    view_problem,
)

SIZES = ((240, 320), (48, 64), (24, 32), (12, 16))
WORKSPACE = ((0.30, -0.15, 0.0), (0.60, 0.15, 0.30))


def _noise(rng, size, levels, colour, views=6):
    """Views of i.i.d. noise, drawn independently per view and pixel, grey levels 0..levels-1."""
    shape = (views, *size, 3 if colour else 1)
    x = rng.integers(0, levels, shape).astype(np.uint8)
    return x if colour else np.repeat(x, 3, axis=-1)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("levels", (2, 12, 64, 256))
@pytest.mark.parametrize("colour", (False, True), ids=("grey", "colour"))
def test_noise_of_any_level_is_refused(size, levels, colour):
    rng = np.random.default_rng(levels)
    for _ in range(5):
        views = _noise(rng, size, levels, colour)
        assert view_problem(views) == FEATURELESS
        assert np.all(structure_score(views) < STRUCTURE_Z)


def test_gaussian_noise_about_a_grey_level_is_refused():
    rng = np.random.default_rng(1)
    for mean, sigma in ((6, 3), (128, 2), (128, 40)):
        views = np.clip(rng.normal(mean, sigma, (6, 48, 64, 3)), 0, 255).round().astype(np.uint8)
        assert view_problem(views) == FEATURELESS


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_black_uniform_and_shaded_blank_views_are_refused(size):
    h, w = size
    y, x = np.mgrid[0:h, 0:w] / max(h, w)
    r2 = (x - 0.5 * w / max(h, w)) ** 2 + (y - 0.5 * h / max(h, w)) ** 2
    blank = {
        "black": np.zeros((h, w)),
        "uniform": np.full((h, w), 173.0),
        "gradient": 100 + 40 * x + 10 * y,
        "vignetted wall": 200 - 240 * r2,
    }
    rng = np.random.default_rng(2)
    for name, image in blank.items():
        views = np.repeat(np.clip(image, 0, 255).round().astype(np.uint8)[None, ..., None], 3, -1)
        views = np.repeat(views, 4, axis=0)
        assert view_problem(views) == FEATURELESS, name
        noisy = np.clip(views + rng.normal(0, 3, views.shape), 0, 255).astype(np.uint8)
        assert view_problem(noisy) == FEATURELESS, f"{name} with noise"


def test_structure_under_noise_passes_and_one_structured_view_is_not_enough():
    rng = np.random.default_rng(3)
    h, w = 48, 64
    y, x = np.mgrid[0:h, 0:w]
    checker = np.where((x // 8 + y // 8) % 2 == 0, 4.0, 8.0)  # a dim pattern: grey levels 4-8
    views = np.repeat(np.repeat(checker[None, ..., None], 3, -1), 3, axis=0)
    noisy = np.clip(views + rng.normal(0, 2, views.shape), 0, 255).round().astype(np.uint8)
    assert view_problem(noisy) is None
    lone = _noise(rng, (h, w), 12, colour=False, views=3)
    lone[0] = noisy[0]
    assert view_problem(lone) == FEATURELESS  # no second view to place anything by parallax


def test_a_fine_print_that_block_averages_would_erase_passes():
    # The NeRF tests' synthetic scene: a print of 2-3 pixel squares at 24 x 32 pixels.
    from rgbgrasp_agent.nerf import synthetic

    k = synthetic.intrinsics(32, 24, fov_y_deg=52)
    poses = synthetic.circle(np.array([0.45, 0.0, 0.0]), 4, 360, radius=0.2, height=0.6)
    views, _ = synthetic.render_views(synthetic.Scene(), poses, k, 24, 32)
    assert view_problem(views.rgb) is None


def test_views_too_small_to_judge_are_refused():
    assert view_problem(np.random.default_rng(4).integers(0, 255, (4, 4, 4, 3))) == FEATURELESS


def test_the_default_agent_refuses_dark_noise_without_training():
    from rgbgrasp_agent.policy import make_agent
    from rgbgrasp_agent.reconstruction.nerf import NoReconstruction

    poses = np.stack([np.eye(4)] * 4)
    poses[:, :3, :3] = np.diag([1.0, -1.0, -1.0])
    poses[:, :3, 3] = [[0.45, y, 0.5] for y in (-0.06, -0.02, 0.02, 0.06)]
    k = np.array([[40.0, 0.0, 31.5], [0.0, 40.0, 23.5], [0.0, 0.0, 1.0]])
    dark = _noise(np.random.default_rng(5), (48, 64), 12, colour=False, views=4)
    obs = {"rgb": dark, "cam2world_cv": poses, "intrinsic_cv": k}
    plan = make_agent("rgbgrasp", WORKSPACE).decide(obs)
    assert plan.action["no_grasp"] == 1 and plan.no_grasp_reason == FEATURELESS
    assert isinstance(plan.reconstruction, NoReconstruction)
    assert plan.timing["reconstruct_s"] < 1.0  # refused up front, not trained


@pytest.mark.parametrize("trajectory", ("approach", "circular-360", "circular-90"))
@pytest.mark.parametrize("materials", ("diffuse", "specular", "transparent", "mixed"))
def test_the_environments_real_views_pass(materials, trajectory):
    # The smallest images hold the least structure: if they pass, larger ones do.
    import gymnasium as gym

    import rgbgrasp_env  # noqa: F401  (registers the environments)

    for size in ((24, 32), (48, 64)):
        env = gym.make(
            "RGBGrasp/Pile-v1",
            materials=materials,
            trajectory=trajectory,
            num_views=4,
            image_size=size,
            robot="flying",
        )
        obs, _ = env.reset(seed=1)
        env.close()
        assert view_problem(obs["rgb"]) is None
        assert np.all(structure_score(obs["rgb"]) > 2 * STRUCTURE_Z)
