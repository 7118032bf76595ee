"""Training: ``fit(views, prior, config)`` for a batch of views, and ``NerfTrainer`` for the
paper's incremental setting, where views arrive one at a time while the arm moves and training
continues between arrivals.

Everything that changes with the step (learning rate, rank-loss ramp, proposal annealing,
occupancy updates) is a plain function of the step number. Randomness comes from one seeded
``torch.Generator`` per trainer, so the same seed and views give the same model.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from rgbgrasp_task.workspace import WorkspaceLike

from .config import NerfConfig, preset
from .losses import depth_rank_loss, distortion_loss, interlevel_loss, photometric_loss
from .model import NerfModel
from .views import Box, Views, camera_rays, ends_on_ground, intersect_box

DepthPrior = Callable[[np.ndarray], np.ndarray]
"""``prior(rgb (H, W, 3) uint8) -> (H, W) float32`` relative depth, larger = farther, any scale."""


def learning_rate(step: int, lr: float, lr_final: float, decay_steps: int) -> float:
    """Exponential decay from lr to lr_final over decay_steps, then constant."""
    if decay_steps <= 0:
        return lr_final
    return lr * (lr_final / lr) ** min(1.0, step / decay_steps)


def rank_weight(step: int, weight: float, start: int, warmup: int) -> float:
    """The rank loss weight at `step`: 0 before start, a linear ramp over warmup, then weight."""
    if weight == 0.0 or step < start:
        return 0.0
    if warmup <= 0:
        return weight
    return weight * min(1.0, (step - start + 1) / warmup)


def occupancy_update_due(step: int, warmup: int, every: int) -> bool:
    """Whether the occupancy grid is refreshed before this step."""
    return step >= warmup and (step - warmup) % every == 0


def normalize_prior(prior: np.ndarray) -> np.ndarray:
    """Map a relative depth map to roughly [0, 1] by its 2nd-98th percentiles (order preserved);
    only used so that the tie threshold of the rank loss means the same for any prior."""
    lo, hi = np.percentile(prior, [2, 98])
    return ((prior - lo) / max(hi - lo, 1e-12)).astype(np.float32)


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


@dataclass
class StepLog:
    """Losses and time of one training step."""

    step: int
    """Step number (from 0)."""
    loss: float
    """Total weighted loss."""
    photometric: float
    """Photometric MSE."""
    rank: float
    """Unweighted rank loss (0 when off)."""
    seconds: float
    """Wall time of the step."""
    views: int
    """Number of views trained on at this step."""
    extra: dict = field(default_factory=dict)
    """Other unweighted loss terms."""


class NerfTrainer:
    """Trains one NeRF; views may be added at any time (``add_views``) between ``train`` calls.

    Args:
        config: a ``NerfConfig`` or a preset name.
        box: the NeRF's bounding box (``Box.around(workspace)`` for a tabletop workspace).
        prior: the monocular depth prior; needed when the config's rank weight is > 0.
        init: a model to continue training (e.g. an earlier fit of the same scene); it is
            copied, not changed. Its occupancy grid (if any) starts over as all-occupied and
            the step-dependent schedules (learning rate, proposal annealing, rank ramp) start
            at step 0 again.
    """

    def __init__(
        self,
        config: NerfConfig | str,
        box: Box,
        prior: DepthPrior | None = None,
        init: NerfModel | None = None,
    ):
        self.config = preset(config) if isinstance(config, str) else config
        self.box = box
        self.prior = prior
        if self.config.loss.rank_weight > 0 and prior is None:
            raise ValueError(
                f"preset {self.config.name!r} uses the depth rank loss (rank_weight="
                f"{self.config.loss.rank_weight}) and needs a prior callable; pass prior=... or "
                "use 'rgbgrasp-no-rank'"
            )
        tc = self.config.trainer
        self.device = resolve_device(tc.device)
        seed = tc.seed
        if init is not None:
            self.model = copy.deepcopy(init).to(self.device)
            if self.model.occupancy is not None:
                self.model.occupancy.reset()
        else:
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(seed)
                gen = torch.Generator().manual_seed(seed)
                self.model = NerfModel(self.config, box, gen).to(self.device)
        self.generator = torch.Generator(device=self.device).manual_seed(seed + 1)
        grids = [p for n, p in self.model.named_parameters() if n.endswith("encoding.table")]
        others = [p for n, p in self.model.named_parameters() if not n.endswith("encoding.table")]
        # fused: one pass over the multi-million-entry tables instead of one per Adam operation
        self.optimizer = torch.optim.Adam(
            [{"params": grids, "eps": 1e-15}, {"params": others, "eps": 1e-15}],
            lr=tc.lr,
            fused=True,
        )
        self.step = 0
        self.history: list[StepLog] = []
        self._rgb: torch.Tensor | None = None  # (V, H, W, 3) float in [0, 1]
        self._prior: torch.Tensor | None = None  # (V, H, W) normalised prior
        self._poses = torch.zeros(0, 4, 4, device=self.device)
        self._k: torch.Tensor | None = None
        self._hw: tuple[int, int] | None = None
        self._box_pixels = torch.zeros(
            0, 3, dtype=torch.long, device=self.device
        )  # (M, 3) v,row,col
        self._ground_pixels = torch.zeros_like(self._box_pixels)  # rays that end on the table

    @property
    def num_views(self) -> int:
        return 0 if self._rgb is None else int(self._rgb.shape[0])

    def add_views(self, views: Views) -> None:
        """Add views (all with the same image size and intrinsics as earlier ones)."""
        if not isinstance(views, Views):
            raise TypeError(f"add_views expects a Views, got {type(views).__name__}")
        if self._hw is None:
            self._hw = (views.height, views.width)
            self._k = torch.as_tensor(views.intrinsic_cv, dtype=torch.float32, device=self.device)
        elif (views.height, views.width) != self._hw:
            raise ValueError(f"views of size {(views.height, views.width)} after {self._hw}")
        elif not np.allclose(views.intrinsic_cv, self._k.cpu().numpy(), rtol=1e-5, atol=1e-3):
            raise ValueError("all views of one trainer must share the intrinsics")
        rgb = torch.as_tensor(views.rgb, device=self.device).float() / 255.0
        self._rgb = rgb if self._rgb is None else torch.cat([self._rgb, rgb], 0)
        if self.prior is not None and self.config.loss.rank_weight > 0:
            maps = []
            for img in views.rgb:
                p = np.asarray(self.prior(img), dtype=np.float32)
                if p.shape != img.shape[:2]:
                    raise ValueError(
                        f"prior returned shape {p.shape} for an image of {img.shape[:2]}"
                    )
                if not np.all(np.isfinite(p)):
                    raise ValueError("prior returned NaN or inf depth")
                maps.append(normalize_prior(p))
            pri = torch.as_tensor(np.stack(maps), device=self.device)
            self._prior = pri if self._prior is None else torch.cat([self._prior, pri], 0)
        poses = torch.as_tensor(views.cam2world_cv, dtype=torch.float32, device=self.device)
        self._poses = torch.cat([self._poses, poses], 0)
        self._index_box_pixels(self.num_views - views.num_views)
        if self.step == 0:
            self._initialize_background()

    def _index_box_pixels(self, first: int) -> None:
        """Remember the pixels of views first.. whose rays meet the box: the random rays of a batch
        are drawn from them (a ray that misses the box only shows the background, which is
        initialised from the views and still trained by the rays that leave the box). Rank-loss
        patches are centred on the subset whose rays end on the table inside the box
        (`ends_on_ground`): elsewhere the true surface may lie beyond the box, the rendered depth
        cannot follow the prior farther, and the hinge would pull its neighbours nearer instead
        (the whole scene drifts towards the cameras)."""
        h, w = self._hw
        vv, uu = torch.meshgrid(
            torch.arange(h, device=self.device), torch.arange(w, device=self.device), indexing="ij"
        )
        vv, uu = vv.reshape(-1), uu.reshape(-1)
        found, ground = [], []
        for i in range(first, self.num_views):
            o, d = camera_rays(self._poses[i], self._k, uu.float(), vv.float())
            hit = intersect_box(o, d, self.box)[2]
            idx = torch.stack([torch.full_like(vv, i), vv, uu], -1)
            found.append(idx[hit])
            ground.append(idx[hit & ends_on_ground(o, d, self.box)])
        self._box_pixels = torch.cat([self._box_pixels, *found], 0)
        self._ground_pixels = torch.cat([self._ground_pixels, *ground], 0)

    def _initialize_background(self) -> None:
        """Fit the background texture to the pixels of the views so far (before training)."""
        v, h, w = self._rgb.shape[:3]
        vv, uu = torch.meshgrid(
            torch.arange(0, h, 2, device=self.device),
            torch.arange(0, w, 2, device=self.device),
            indexing="ij",
        )
        vv, uu = vv.reshape(-1), uu.reshape(-1)
        view = torch.arange(v, device=self.device).repeat_interleave(vv.numel())
        vv, uu = vv.repeat(v), uu.repeat(v)
        o, d = camera_rays(self._poses[view], self._k, uu.float(), vv.float())
        self.model.background.initialize(o, d, self._rgb[view, vv, uu])

    def _sample_batch(self) -> dict[str, torch.Tensor]:
        """Random pixels over all views, plus the rank loss's local patches (last in the
        batch)."""
        tc, lc = self.config.trainer, self.config.loss
        h, w = self._hw
        g, dev = self.generator, self.device
        use_rank = self._prior is not None and lc.rank_weight > 0 and len(self._ground_pixels) > 0
        n_patch = lc.rank_patches * lc.rank_pixels_per_patch if use_rank else 0
        n_rand = max(tc.rays_per_batch - n_patch, 1)
        if len(self._box_pixels) == 0:
            raise RuntimeError(
                "no pixel of the views sees the NeRF box: do the cameras look at it?"
            )
        pick = torch.randint(0, len(self._box_pixels), (n_rand,), generator=g, device=dev)
        pixels = self._box_pixels[pick]
        view, vv, uu = pixels.unbind(-1)
        if use_rank:
            size = max(2, int(round(lc.rank_patch_fraction * h)))
            centre = torch.randint(
                0, len(self._ground_pixels), (lc.rank_patches,), generator=g, device=dev
            )
            pv, top, left = self._ground_pixels[centre, :, None].unbind(1)
            top = (top - size // 2).clamp(0, max(h - size, 0))
            left = (left - size // 2).clamp(0, max(w - size, 0))
            k = lc.rank_pixels_per_patch
            dv = torch.randint(0, size, (lc.rank_patches, k), generator=g, device=dev)
            du = torch.randint(0, size, (lc.rank_patches, k), generator=g, device=dev)
            view = torch.cat([view, pv.expand(-1, k).reshape(-1)])
            vv = torch.cat([vv, (top + dv).clamp(max=h - 1).reshape(-1)])
            uu = torch.cat([uu, (left + du).clamp(max=w - 1).reshape(-1)])
        target = self._rgb[view, vv, uu]  # (R, 3)
        o, d = camera_rays(self._poses[view], self._k, uu.float(), vv.float())
        batch = {
            "origins": o,
            "dirs": d,
            "target": target,
            "n_rand": torch.tensor(n_rand),
            "pixels": torch.stack([view, vv, uu], -1),  # (R, 3) view, row, column
        }
        if use_rank:
            pri = self._prior[view[n_rand:], vv[n_rand:], uu[n_rand:]]
            batch["prior"] = pri
        return batch

    def train_step(self) -> StepLog:
        """One optimisation step on a fresh batch."""
        if self.num_views == 0:
            raise RuntimeError("NerfTrainer.train_step: no views yet; call add_views first")
        t0 = time.perf_counter()
        cfg, model, step = self.config, self.model, self.step
        sc, lc, tc = cfg.sampler, cfg.loss, cfg.trainer
        model.train()
        if model.occupancy is not None and occupancy_update_due(
            step, sc.occupancy_warmup_steps, sc.occupancy_update_every
        ):
            model.occupancy.update(model.field.density, self.generator)
        lr = learning_rate(step, tc.lr, tc.lr_final, tc.lr_decay_steps)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        b = self._sample_batch()
        near, far, hit = intersect_box(b["origins"], b["dirs"], self.box)
        fill = torch.rand(b["origins"].shape, generator=self.generator, device=self.device)
        bg = model.background(b["origins"], b["dirs"], fill)  # (R, 3)
        out = model.render_rays(
            b["origins"],
            b["dirs"],
            near,
            far,
            step=step,
            training=True,
            generator=self.generator,
            background=bg,
        )
        # a ray that misses the box shows only the background model
        loss_photo = photometric_loss(torch.where(hit[:, None], out["rgb"], bg), b["target"])
        terms = {"photometric": loss_photo}
        total = loss_photo
        if out["proposal"] is not None and lc.interlevel_weight > 0:
            terms["interlevel"] = interlevel_loss(
                out["bins"], out["weights"], out["proposal"].bins, out["proposal"].weights
            )
            total = total + lc.interlevel_weight * terms["interlevel"]
        if lc.distortion_weight > 0:
            terms["distortion"] = distortion_loss(out["bins"], out["weights"])
            total = total + lc.distortion_weight * terms["distortion"]
        rw = rank_weight(step, lc.rank_weight, lc.rank_start_step, lc.rank_warmup_steps)
        rank_value = 0.0
        if "prior" in b:
            n = int(b["n_rand"])
            depth = out["depth"][n:].view(lc.rank_patches, -1) / self.box.scale  # box units
            pri = b["prior"].view(lc.rank_patches, -1)
            ok = hit[n:] & ends_on_ground(b["origins"][n:], b["dirs"][n:], self.box)
            ok = ok.view(lc.rank_patches, -1)
            half = depth.shape[1] // 2
            valid = (ok[:, :half] & ok[:, half : 2 * half]).reshape(-1)
            rank = depth_rank_loss(
                depth[:, :half].reshape(-1)[valid],
                depth[:, half : 2 * half].reshape(-1)[valid],
                pri[:, :half].reshape(-1)[valid],
                pri[:, half : 2 * half].reshape(-1)[valid],
                margin=lc.rank_margin_m / self.box.scale,
                min_prior_gap=lc.rank_min_prior_gap,
            )
            terms["rank"] = rank
            rank_value = float(rank.detach())
            if rw > 0:
                total = total + rw * rank
        if not torch.isfinite(total):
            raise FloatingPointError(
                f"NeRF training diverged at step {step}: loss terms "
                + ", ".join(f"{k}={float(v.detach()):.4g}" for k, v in terms.items())
            )
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        self.step += 1
        log = StepLog(
            step=step,
            loss=float(total.detach()),
            photometric=float(loss_photo.detach()),
            rank=rank_value,
            seconds=time.perf_counter() - t0,
            views=self.num_views,
            extra={k: float(v.detach()) for k, v in terms.items()},
        )
        self.history.append(log)
        return log

    def train(
        self,
        steps: int | None = None,
        time_budget_s: float | None = None,
        patience: int | None = None,
        callback: Callable[[StepLog], None] | None = None,
    ) -> list[StepLog]:
        """Run up to `steps` steps (default: the config's), stopping early on the time budget or
        when the smoothed photometric loss stops improving; returns the logs of these steps."""
        tc = self.config.trainer
        steps = tc.steps if steps is None else steps
        budget = tc.time_budget_s if time_budget_s is None else time_budget_s
        patience = tc.patience if patience is None else patience
        threads = torch.get_num_threads()
        if tc.num_threads is not None:
            torch.set_num_threads(tc.num_threads)
        logs: list[StepLog] = []
        start = time.perf_counter()
        best, best_step, ema = math.inf, 0, None
        try:
            for i in range(steps):
                log = self.train_step()
                logs.append(log)
                if callback is not None:
                    callback(log)
                ema = log.photometric if ema is None else 0.9 * ema + 0.1 * log.photometric
                if ema < 0.99 * best:
                    best, best_step = ema, i
                if patience is not None and i - best_step >= patience:
                    break
                if budget is not None and time.perf_counter() - start >= budget:
                    break
        finally:
            torch.set_num_threads(threads)
        return logs


def fit(
    views: Views,
    prior: DepthPrior | None = None,
    config: NerfConfig | str = "rgbgrasp",
    box: Box | None = None,
    workspace: WorkspaceLike | None = None,
    steps: int | None = None,
    init: NerfModel | None = None,
) -> NerfModel:
    """Train a NeRF on `views` and return it (its ``.history`` holds the step logs).

    Args:
        views: the trajectory's views.
        prior: monocular depth prior for the rank loss (required by ``rgbgrasp``).
        config: a ``NerfConfig`` or a preset name (``rgbgrasp``, ``rgbgrasp-no-rank``,
            ``instant-ngp``).
        box: the NeRF's bounding box; or give `workspace` (a `Workspace` or a (lower, upper)
            pair) and the box is ``Box.around(workspace, config.box_margin_m,
            config.box_below_m)``.
        steps: overrides ``config.trainer.steps``.
        init: continue training this model (copied, not changed) instead of a new one: its
            schedules start at step 0 again (see `NerfTrainer`).
    """
    cfg = preset(config) if isinstance(config, str) else config
    if box is None:
        if workspace is None:
            raise ValueError("fit needs a box or a workspace")
        box = Box.around(workspace, cfg.box_margin_m, cfg.box_below_m)
    trainer = NerfTrainer(cfg, box, prior, init)
    trainer.add_views(views)
    trainer.train(steps)
    model = trainer.model
    model.history = trainer.history
    return model
