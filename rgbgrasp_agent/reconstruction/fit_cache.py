"""A directory of fitted NeRFs, keyed by everything the fit is made of.

A study that changes only what is made of a reconstruction (the detector, the depth read off the
field) does not need to train again: `NerfReconstructor(fit_cache=DIR)` stores each fit it
trains in DIR and loads it, instead of training, when the same fit is asked for again. The key
is a SHA-256 digest of the views (rgb, poses, intrinsics), the `NerfConfig` and the workspace (a
setting added since at what the code did before it left out, so older fits keep their keys:
`config_key_text`), the steps, the prior's depth on the first view, and torch's version. A
setting removed from a config (`settings_removed`) changes its text, so fits cached before the
removal are trained again: caches are local, never committed. The key does not include the CPU
or the thread count: the same inputs can give slightly different models on different CPUs
(`NerfConfig.mlp_backend`), and the cache returns whichever was trained first. A model is some
megabytes (its hash tables).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

FIT_CACHE_VERSION = 1
"""Bumped when what a stored fit holds changes; older entries are then ignored."""


def fit_key(
    rgb: np.ndarray,
    cam2world_cv: np.ndarray,
    intrinsic_cv: np.ndarray,
    config: Any,
    steps: int | None,
    prior: Callable[[np.ndarray], np.ndarray] | None,
) -> str:
    """The hex digest naming one fit: views, config (`config_key_text`), steps, the prior's
    depth on the first view computed with one torch thread (None: no prior), torch's version."""
    import torch

    digest = hashlib.sha256()
    for array in (rgb, cam2world_cv, intrinsic_cv):
        a = np.ascontiguousarray(array)
        digest.update(f"{a.dtype}{a.shape}".encode())
        digest.update(a.tobytes())
    digest.update(config_key_text(config).encode())
    digest.update(f"steps={steps} torch={torch.__version__} v={FIT_CACHE_VERSION}".encode())
    if prior is not None:
        # A network's reductions split by torch's thread count and their last bits follow:
        # with the process's own count, a fit trained at one thread was missed at two.
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            depth = prior(np.asarray(rgb[0]))
        finally:
            torch.set_num_threads(threads)
        digest.update(np.ascontiguousarray(depth, np.float32).tobytes())
    return digest.hexdigest()


def config_key_text(config: Any) -> str:
    """The text of `config` a fit's key holds: its repr, without the settings its class names in
    `settings_before_they_existed` (`rgbgrasp_task.config_record`) where they are at what the
    code did before they existed, in it and in the configs it holds (`TrainerConfig`'s). So a
    fit made before a setting was added keeps its key for a config that asks for what it got
    (`NerfConfig(mlp_backend="torch")`), and the key of any other value is another one."""
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        return repr(config)
    before = getattr(type(config), "settings_before_they_existed", None) or {}
    shown = [
        f"{f.name}={config_key_text(getattr(config, f.name))}"
        for f in dataclasses.fields(config)
        if f.repr and not (f.name in before and getattr(config, f.name) == before[f.name])
    ]
    return f"{type(config).__qualname__}({', '.join(shown)})"


class FitCache:
    """Fitted models stored as `<directory>/<key>.pt` (the model and the seconds its fit took)."""

    def __init__(self, directory: str | os.PathLike) -> None:
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)

    def load(self, key: str) -> tuple[Any, float] | None:
        """(model, seconds the fit took when it was trained), or None when `key` is not held."""
        import torch

        path = self.directory / f"{key}.pt"
        if not path.is_file():
            return None
        entry = torch.load(path, weights_only=False)
        return entry["model"], float(entry["fit_s"])

    def fit(self, key: str, train: Callable[[], Any]) -> tuple[Any, bool]:
        """The model stored under `key`, or `train()`'s, stored there; and whether it was
        loaded. Written to a temporary file first, so a crash leaves no torn entry."""
        held = self.load(key)
        if held is not None:
            return held[0], True
        import torch

        start = time.perf_counter()
        model = train()
        fit_s = time.perf_counter() - start
        fd, tmp = tempfile.mkstemp(dir=self.directory, suffix=".tmp")
        os.close(fd)
        torch.save({"model": model, "fit_s": fit_s}, tmp)
        os.replace(tmp, self.directory / f"{key}.pt")
        return model, False
