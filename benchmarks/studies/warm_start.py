"""A NeRF warm-started within a clutter-removal round: a plug-in reconstructor that wraps the
built-in `NerfReconstructor` (its `inner`), as a user would write one.

The first observation of a round is reconstructed by `inner` (from scratch, with its steps);
each later one continues training the previous observation's NeRF on the new views for
`warm_start_steps` steps (`rgbgrasp_agent.nerf.fit(init=...)`: the model is copied, its
schedules start at step 0 again) and is read as `inner` reads its own fits
(`NerfReconstructor.reconstruction`). `reset()`, which `GraspingAgent.reset` calls at the start
of a round, forgets the previous NeRF. Within a round the scene changes only where an object was
lifted, so fewer steps may do; a lifted object can survive in the continued NeRF as a ghost
(`benchmarks/studies/nerf_warm_start.py` measures it against training from scratch).

On the command line it wraps a NeRF method's own reconstructor with the default 100 steps:
`--methods rgbgrasp --reconstructor benchmarks.studies.warm_start:warm_start`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from rgbgrasp_agent.nerf import Views, fit
from rgbgrasp_agent.reconstruction.base import check_views
from rgbgrasp_agent.reconstruction.nerf import (
    NerfReconstruction,
    NerfReconstructor,
    NoReconstruction,
)
from rgbgrasp_agent.reconstruction.view_check import view_problem
from rgbgrasp_task.workspace import WorkspaceLike


class WarmStartReconstructor:
    """`inner`'s reconstruction of a round's first observation, then each later one continued
    from the previous NeRF for `warm_start_steps` training steps (see the module docstring).

    Args:
        inner: the NeRF reconstructor whose config, prior, workspace box and readout (cloud
            stride, cloud settings, depth estimate) every fit uses.
        warm_start_steps: training steps of each continued fit, >= 1.
    """

    uses_ground_truth = False

    def __init__(self, inner: NerfReconstructor, warm_start_steps: int = 100) -> None:
        if not isinstance(inner, NerfReconstructor):
            raise TypeError(f"inner must be a NerfReconstructor, got {type(inner).__name__}")
        if not (isinstance(warm_start_steps, int) and warm_start_steps >= 1):
            raise ValueError(f"warm_start_steps must be an int >= 1, got {warm_start_steps!r}")
        self.inner = inner
        self.warm_start_steps = warm_start_steps
        self._previous: Any = None

    def reset(self) -> None:
        """Start a new round: the next observation is reconstructed from scratch."""
        self._previous = None

    def continue_from(self, reconstruction: NerfReconstruction) -> None:
        """Continue the next observation's fit from `reconstruction`'s NeRF."""
        self._previous = reconstruction.model

    def reconstruct(self, obs: Mapping[str, np.ndarray]) -> NerfReconstruction | NoReconstruction:
        if self._previous is None:
            reconstruction = self.inner.reconstruct(obs)
        else:
            poses, k, h, w = check_views(obs)
            rgb = np.asarray(obs["rgb"])
            if (problem := view_problem(rgb)) is not None:
                return NoReconstruction(poses.copy(), k.copy(), (h, w), problem)
            inner = self.inner
            model = fit(
                Views(rgb, poses, k),
                inner.prior,
                inner.nerf_config,
                workspace=inner.bounds,
                steps=self.warm_start_steps,
                init=self._previous,
            )
            reconstruction = inner.reconstruction(model, poses, k, (h, w))
        if isinstance(reconstruction, NerfReconstruction):
            self._previous = reconstruction.model
        return reconstruction


def warm_start(
    workspace: WorkspaceLike | None = None, *, inner: NerfReconstructor, warm_start_steps: int = 100
) -> WarmStartReconstructor:
    """The reconstructor factory of `--reconstructor benchmarks.studies.warm_start:warm_start`:
    wraps the method's own NeRF reconstructor (`inner`; the workspace is `inner`'s)."""
    return WarmStartReconstructor(inner, warm_start_steps)
