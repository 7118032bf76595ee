"""`AntipodalGraspDetector`: the pipeline of the antipodal detector (see the package docstring)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from rgbgrasp_agent.grasping.antipodal.candidates import approach_directions, sample_rays
from rgbgrasp_agent.grasping.antipodal.cloud import ObjectCloud, object_cloud
from rgbgrasp_agent.grasping.antipodal.config import AntipodalDetectorConfig
from rgbgrasp_agent.grasping.antipodal.evaluate import DetectionContext, evaluate_batch
from rgbgrasp_agent.grasping.antipodal.grasps import (
    GraspFields,
    refine_widths,
    suppress,
    to_grasp,
)
from rgbgrasp_agent.grasping.detector import validate_point_cloud
from rgbgrasp_agent.grasping.scene import SceneEstimate
from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand import PANDA_HAND, HandGeometry
from rgbgrasp_task.workspace import Workspace, WorkspaceLike


class AntipodalGraspDetector:
    """Antipodal sampling detector for a parallel-jaw hand; see the package docstring.

    Keyword arguments override fields of `AntipodalDetectorConfig`, so
    `make_detector("antipodal", top_k=8)` works; or pass a whole `config`.

    The hand: with none given (the default), `detect` plans for the scene's hand
    (`SceneEstimate.hand`) and `detect_points` for its `hand` argument, or `PANDA_HAND`. A
    `hand` given here (or in `config`) is pinned: it wins over the scene's and the argument's.
    """

    record_excludes = ("last_counts",)
    """What the last detection counted, not what the detector is (`rgbgrasp_task.config_record`)."""

    def __init__(
        self,
        config: AntipodalDetectorConfig | None = None,
        *,
        hand: HandGeometry | None = None,
        **overrides: object,
    ):
        removed = sorted(set(overrides) & set(AntipodalDetectorConfig.settings_removed))
        if removed:
            raise TypeError(
                f"unknown option {', '.join(removed)} of the antipodal detector: removed from the "
                "library after commit 96f0e41 (benchmarks/studies/README.md)"
            )
        base = config if config is not None else AntipodalDetectorConfig()
        if hand is not None:
            overrides["hand"] = hand
        if overrides:
            base = replace(base, **overrides)
        self.config = base
        self._directions = approach_directions(base.cone_tilts, base.cone_azimuths)
        self.last_counts: dict[str, int] = {}
        """Candidates left after each check in the last call that sampled any (diagnostics);
        where the call tried a second time (`retry_contacts`), the second try's, with
        `"retried": 1`."""

    def detect(self, scene: SceneEstimate, *, seed: int | None = None) -> list[Grasp]:
        """Grasps on the scene's cloud, best first (`GraspDetector.detect`); [] for an empty
        cloud. Reads `scene.cloud` (points, and normals and colours where given),
        `scene.workspace`, `scene.hand` (unless the constructor pinned a hand) and
        `scene.true_surfaces`."""
        cloud = scene.cloud
        if len(cloud.points) == 0:
            return []
        return self.detect_points(
            cloud.points,
            scene.workspace,
            normals=cloud.normals,
            colors=cloud.colors,
            seed=seed,
            hand=scene.hand,
            true_surfaces=scene.true_surfaces,
        )

    def detect_points(
        self,
        points: np.ndarray,
        workspace: WorkspaceLike,
        *,
        normals: np.ndarray | None = None,
        colors: np.ndarray | None = None,
        seed: int | None = None,
        hand: HandGeometry | None = None,
        true_surfaces: bool = False,
    ) -> list[Grasp]:
        """Grasps on a world-frame cloud, best first; an empty list when nothing is graspable.

        Args:
            points: (N, 3) positions, metres; empty or non-finite raises ValueError.
            workspace: where grasps may be (`Workspace.coerce`); its lower z is the table top.
            normals: optional (N, 3) surface normals; estimated by PCA where None.
            colors: optional (N, 3) colours; unused.
            seed: seeds the sampling (the config's `seed` where None).
            hand: the hand to plan for, unless the constructor pinned one; `PANDA_HAND` where
                neither gives one.
            true_surfaces: the cloud is the scene's true surfaces (ground truth), not an
                estimate of them: `min_chord_estimated` (no grasp on an estimate closes on
                less material) does not apply.
        """
        points, normals, _ = validate_point_cloud(points, normals, colors)
        ws = Workspace.coerce(workspace)
        lower, upper = np.asarray(ws.lower), ws.upper
        cfg = self.config
        hand = self.hand_for(hand)
        rng = np.random.default_rng(cfg.seed if seed is None else seed)

        cloud = object_cloud(points, normals, lower, upper, cfg)
        if cloud is None:
            return []
        context = DetectionContext.build(cloud, self._directions, lower, upper, hand, cfg)
        kept = self._sample_and_check(cloud, context, cfg.num_contacts, rng, true_surfaces)
        if len(kept) == 0 and cfg.retry_contacts > cfg.num_contacts:
            kept = self._sample_and_check(cloud, context, cfg.retry_contacts, rng, true_surfaces)
            self.last_counts["retried"] = 1
        return [to_grasp(kept, i, cfg.hand_x_hint) for i in range(len(kept))]

    def _sample_and_check(
        self,
        cloud: ObjectCloud,
        context: DetectionContext,
        num_contacts: int,
        rng: np.random.Generator,
        true_surfaces: bool,
    ) -> GraspFields:
        """Steps 4 to 6 of the package docstring for `num_contacts` sampled contacts: the
        suppressed, width-tightened survivors (past the floor on an estimate), best first;
        `last_counts` says how many passed each check."""
        cfg = replace(context.config, num_contacts=num_contacts)
        ci, di, closing = sample_rays(cloud.normals, cloud.contact_pool, self._directions, cfg, rng)
        self.last_counts = counts = {"rays": len(ci)}
        found = GraspFields.concatenate(
            [
                evaluate_batch(cloud.points[ci[s]], di[s], closing[s], context, counts)
                for s in _batches(len(ci), cfg.batch_size)
            ]
        )
        kept = suppress(found, cfg.nms_distance, cfg.nms_angle, cfg.top_k)
        counts["kept"] = len(kept)
        chords = refine_widths(kept, cloud.points, cloud.tree, context.hand, cfg.finger_clearance)
        if not true_surfaces and cfg.min_chord_estimated > 0.0:
            kept = kept.take(np.flatnonzero(chords >= cfg.min_chord_estimated))
            counts["past_the_walls"] = len(kept)
        return kept

    def hand_for(self, given: HandGeometry | None = None) -> HandGeometry:
        """The hand a call plans for: the constructor's if set, else `given`, else `PANDA_HAND`."""
        if self.config.hand is not None:
            return self.config.hand
        return given if given is not None else PANDA_HAND


def _batches(n: int, size: int) -> list[slice]:
    return [slice(i, min(i + size, n)) for i in range(0, n, size)]
