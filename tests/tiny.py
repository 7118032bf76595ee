"""Tiny settings the protocol and benchmark tests share: a few small views of a few objects,
seen by the flying hand (no arm to plan), so a round takes seconds."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rgbgrasp_env.protocol.config import ProtocolConfig, method_spec

TINY_OBSERVATION: dict[str, Any] = {"num_views": 3, "image_size": (48, 64), "robot": "flying"}


def tiny_config(methods: Sequence[str], **fields: Any) -> ProtocolConfig:
    """Built-in `methods` on pile / mixed at `TINY_OBSERVATION`, 3 objects, 2 rounds from seed
    1; `fields` override any of it."""
    defaults = {
        "scenes": ("pile",),
        "materials": ("mixed",),
        "rounds": 2,
        "seed": 1,
        "num_objects": 3,
        **TINY_OBSERVATION,
    }
    return ProtocolConfig(policies=tuple(method_spec(m) for m in methods), **{**defaults, **fields})
