"""The shipped weights: they load with weights_only, carry their record, and order depth sanely."""

from __future__ import annotations

import numpy as np
import torch

from rgbgrasp_agent.depth_prior import load_depth_prior, training_record
from rgbgrasp_agent.depth_prior.interface import DEFAULT_WEIGHTS, weights_dir
from rgbgrasp_agent.depth_prior.metrics import MetricAccumulator, evaluate_image


def test_weights_file_is_small_loads_safely_and_has_its_record() -> None:
    path = weights_dir() / DEFAULT_WEIGHTS
    assert path.stat().st_size < 5_000_000
    blob = torch.load(path, weights_only=True)
    assert set(blob) == {"config", "state_dict"}
    record = training_record()
    assert record["weights"] == DEFAULT_WEIGHTS
    assert record["parameters"] == sum(
        v.numel()
        for k, v in blob["state_dict"].items()
        if not k.endswith(("running_mean", "running_var", "num_batches_tracked"))
    )
    stage = record["stages"][-1]
    assert stage["command"].startswith("python -m rgbgrasp_agent.depth_prior.train")
    assert stage["epochs_done"] >= 1 and stage["train_images"] > 1000
    assert all(d["command"] for d in stage["data"])


def test_shipped_prior_orders_an_environment_scene_of_test_objects() -> None:
    import gymnasium as gym

    import rgbgrasp_env  # noqa: F401  (registers the ids)

    env = gym.make(
        "RGBGrasp/Pile-v1",
        materials="mixed",
        object_set="test",
        num_objects=5,
        image_size=(240, 320),
        robot="flying",
        num_views=3,
    )
    obs, info = env.reset(seed=11)
    env.close()
    pred = load_depth_prior()(obs["rgb"])
    assert pred.shape == (3, 240, 320) and np.isfinite(pred).all()
    acc = {"objects": MetricAccumulator(), "all": MetricAccumulator()}
    rng = np.random.default_rng(0)
    for p, d, s in zip(pred, info["gt_depth"], info["gt_segmentation"], strict=True):
        acc["objects"].add(evaluate_image(p, d, s > 0, rng))
        acc["all"].add(evaluate_image(p, d, np.ones_like(s, dtype=bool), rng))
    # Measured with the shipped weights: 0.908 on objects, 0.971 on all pixels, AbsRel 0.024.
    # A prior that only knows "higher in the image is farther" gets about 0.7 on objects.
    assert acc["objects"].pairs > 10000 and acc["objects"].ordinal_accuracy > 0.85
    assert acc["all"].ordinal_accuracy > 0.94
    assert acc["all"].abs_rel < 0.04
