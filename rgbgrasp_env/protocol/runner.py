"""The environments and policies of a config, built once per process, and the benchmark round:
`RoundRunner.run(key)` plays round `key` of a config and returns its lines.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rgbgrasp_env.protocol.config import ProtocolConfig
from rgbgrasp_env.protocol.records import RoundKey, attempt_line, round_line
from rgbgrasp_env.protocol.round_loop import Observer, RoundResult, Step, play_round


def make_env(
    config: ProtocolConfig,
    scene: str,
    materials: str,
    trajectory: str,
    render_mode: str | None = None,
) -> Any:
    """The environment of one cell, as the protocol builds it (sensor depth on, for the RGB-D
    methods; the depth sensor draws from the environment's random stream, so every policy sees
    the same scenes); `render_mode="rgb_array"` adds the overview camera and changes nothing
    else."""
    import gymnasium as gym

    import rgbgrasp_env  # noqa: F401  (registers the environments)

    return gym.make(
        env_id(scene),
        num_objects=config.num_objects,
        materials=materials,
        trajectory=config.trajectory(trajectory),
        num_views=config.num_views,
        image_size=tuple(config.image_size),
        robot=config.robot,
        fingers=config.fingers,
        sensor_depth=True,
        object_set=config.object_set,
        render_mode=render_mode,
    )


def env_id(scene: str) -> str:
    """The registered id of the current version of `scene`'s environment ("pile" ->
    "RGBGrasp/Pile-v1"); ValueError for a scene the environment does not have."""
    from rgbgrasp_env.clutter_removal_env import SCENES

    if scene not in SCENES:
        raise ValueError(f"unknown scene {scene!r}: use one of {SCENES}")
    return f"RGBGrasp/{scene.capitalize()}-v1"


class RoundRunner:
    """Builds a config's environments and policies on first use and plays rounds with them (one
    runner per process: a worker, an actor, or the main process)."""

    def __init__(self, config: ProtocolConfig) -> None:
        self.config = config
        self._envs: dict[tuple[str, str, str], Any] = {}
        self._policies: dict[str, Any] = {}

    def env(self, scene: str, materials: str, trajectory: str) -> Any:
        """The environment of a cell (built on first use)."""
        key = (scene, materials, trajectory)
        if key not in self._envs:
            self._envs[key] = make_env(self.config, scene, materials, trajectory)
        return self._envs[key]

    def policy(self, name: str, workspace: Any, hand: Any = None) -> Any:
        """The policy named `name` in the config (built on first use), for the environment's
        `workspace` and `hand` (`PolicySpec.build`)."""
        if name not in self._policies:
            self._policies[name] = self.config.policy(name).build(workspace, hand)
        return self._policies[name]

    def play(self, key: RoundKey, observer: Observer | None = None) -> RoundResult:
        """Play round `key`: the cell's environment and policy, scene seed `seed + round`."""
        name, scene, materials, trajectory, index = key
        env = self.env(scene, materials, trajectory)
        policy = self.policy(name, env.unwrapped.workspace, env.unwrapped.hand)
        return play_round(
            env,
            policy,
            self.config.seed + index,
            observer=observer,
            rmse_stride=self.config.rmse_stride,
        )

    def run(self, key: RoundKey, emit: Callable[[str, dict], None]) -> dict:
        """Play round `key`, `emit("attempt", line)` for each of its decisions in order, and
        return its round line (the line that commits it)."""
        # Each decision's line goes out as the step ends, as a long round goes on.
        result = self.play(key, _EmitAttempts(key, self.config.seed + key[4], emit))
        spec = self.config.policy(key[0])
        return round_line(
            key, result, spec.round_labels(), self.config.trajectory_files.get(key[3])
        )

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()


class RoundWorker:
    """A picklable recipe for a `RoundRunner`, what the executors build in each process."""

    def __init__(self, config: ProtocolConfig) -> None:
        self.config = config

    def __call__(self) -> RoundRunner:
        return RoundRunner(self.config)


class _EmitAttempts:
    """Observer that emits each step's attempt line."""

    def __init__(self, key: RoundKey, seed: int, emit: Callable[[str, dict], None]) -> None:
        self.key, self.seed, self.emit = key, seed, emit

    def on_step(self, index: int, step: Step) -> None:
        self.emit("attempt", attempt_line(self.key, self.seed, index, step))
