"""The warm-start plug-in (`benchmarks.studies.warm_start`): a round's first observation from
scratch, each later one continued from the previous NeRF, from scratch again after a reset; it
wraps the built-in NeRF reconstructor as a `--reconstructor` factory with `inner`."""

from __future__ import annotations

import pytest

from benchmarks.studies.warm_start import WarmStartReconstructor
from rgbgrasp_agent.grasping import make_detector
from rgbgrasp_agent.policy import GraspingAgent, make_agent
from rgbgrasp_agent.reconstruction.nerf import NerfReconstructor
from tests.tiny_nerf import TINY_NERF_WORKSPACE, tiny_nerf_config, tiny_nerf_observation


@pytest.fixture(scope="module")
def obs():
    return tiny_nerf_observation()


def test_warm_start_continues_the_rounds_previous_nerf_until_reset(obs):
    inner = NerfReconstructor(tiny_nerf_config(), TINY_NERF_WORKSPACE, steps=3, cloud_stride=2)
    rec = WarmStartReconstructor(inner, warm_start_steps=1)
    first = rec.reconstruct(obs)
    second = rec.reconstruct(obs)
    assert len(first.model.history) == 3 and len(second.model.history) == 1
    assert second.cloud_stride == 2 and second.image_size == first.image_size  # inner's readout
    # the second started from the first: one step away from it, not from a fresh init
    fresh = (
        NerfReconstructor(tiny_nerf_config(), TINY_NERF_WORKSPACE, steps=1).reconstruct(obs).model
    )
    table = first.model.field.encoding.table
    assert (second.model.field.encoding.table - table).abs().mean() < (
        fresh.field.encoding.table - table
    ).abs().mean()
    agent = GraspingAgent(rec, make_detector("antipodal"), TINY_NERF_WORKSPACE)
    agent.reset()  # a new round: from scratch again
    assert len(rec.reconstruct(obs).model.history) == 3
    with pytest.raises(ValueError, match="warm_start_steps"):
        WarmStartReconstructor(inner, warm_start_steps=0)


def test_the_factory_wraps_a_methods_own_nerf_reconstructor():
    agent = make_agent(
        "rgbgrasp-no-rank",
        TINY_NERF_WORKSPACE,
        reconstructor="benchmarks.studies.warm_start:warm_start",
        reconstructor_options={"steps": 7},
    )
    assert isinstance(agent.reconstructor, WarmStartReconstructor)
    assert agent.reconstructor.warm_start_steps == 100
    assert agent.reconstructor.inner.steps == 7  # the method's options go to its own
    assert agent.reconstructor.inner.nerf_config.name == "rgbgrasp-no-rank"
