"""Building the NeRF's C++ CPU kernels (``hashgrid.cpp``, ``mlp.cpp``) with
``torch.utils.cpp_extension`` into a per-machine cache, once.

A kernel that cannot be built (no compiler, no ninja) warns once and its caller falls back to
PyTorch; ``RGBGRASP_NO_CPP=1`` skips every kernel.

Processes that load a kernel at once take turns through an OS file lock (``build.flock``) held
around torch's own loader. Torch marks a build with a plain ``lock`` file that a killed builder
leaves behind, and every later load would wait on it forever; a process holding the OS lock,
which the OS releases when its holder dies, knows such a file is stale and removes it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import platform
import sys
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import torch

try:
    import fcntl
except ImportError:  # Windows: no flock; torch's own lock file is all there is
    fcntl = None  # type: ignore[assignment]

BUILD_WAIT_S = 900.0
"""How long a process waits for another one's build before it gives up (seconds); a build takes
about a minute, so a longer wait means the other process is stuck or paused."""


def cache_dir(source: Path) -> Path:
    """Where a kernel is built: one folder per source, torch version and machine type
    (``$RGBGRASP_EXTENSION_DIR``, else ``~/.cache/rgbgrasp/torch_extensions``)."""
    root = os.environ.get("RGBGRASP_EXTENSION_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "rgbgrasp" / "torch_extensions"
    key = hashlib.sha1(
        source.read_bytes()
        + torch.__version__.encode()
        + platform.machine().encode()
        + platform.processor().encode()
    ).hexdigest()[:12]
    path = base / f"{source.stem}_{key}"
    path.mkdir(parents=True, exist_ok=True)
    return path


@contextlib.contextmanager
def exclusive_build_dir(build_dir: Path, wait_s: float | None = None) -> Iterator[None]:
    """Hold `build_dir`'s OS file lock (``build.flock``) for the body, waiting at most `wait_s`
    seconds (default `BUILD_WAIT_S`) for another process to release it (TimeoutError naming the
    file after that); while held, remove a ``lock`` file a killed build left behind."""
    wait_s = BUILD_WAIT_S if wait_s is None else wait_s
    if fcntl is None:
        yield
        return
    with open(build_dir / "build.flock", "a+") as handle:
        start = time.monotonic()
        told = False
        while True:
            try:
                fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                waited = time.monotonic() - start
                if waited >= wait_s:
                    raise TimeoutError(
                        f"another process has held {build_dir / 'build.flock'} for "
                        f"{waited:.0f} s (a build takes about a minute); is it stopped?"
                    ) from None
                if not told and waited >= 5.0:
                    print(
                        f"rgbgrasp.nerf: waiting for another process to finish building in "
                        f"{build_dir}...",
                        file=sys.stderr,
                        flush=True,
                    )
                    told = True
                time.sleep(0.2)
        try:
            stale = build_dir / "lock"
            if stale.exists():
                warnings.warn(
                    f"rgbgrasp.nerf: removing {stale}, left by a build that did not finish "
                    "(a killed process)",
                    RuntimeWarning,
                    stacklevel=3,
                )
                stale.unlink(missing_ok=True)
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)


def build_kernel(source: Path, what: str, fallback: str) -> ModuleType | None:
    """Build (first call on a machine, about a minute) or load the extension of `source`;
    None, with a warning naming `what` and `fallback`, if it cannot be built."""
    if os.environ.get("RGBGRASP_NO_CPP"):
        return None
    name = f"rgbgrasp_{source.stem}"
    try:
        from torch.utils import cpp_extension

        flags = ["-O3", "-fopenmp", "-ffast-math", "-fno-finite-math-only"]
        if platform.machine() in ("x86_64", "AMD64"):
            flags.append("-march=native")
        build_dir = cache_dir(source)
        if not any(build_dir.glob(f"{name}*.so")):
            # The only long silence of a first run: say what it is, once per machine.
            print(
                f"rgbgrasp.nerf: building the C++ {what} in {build_dir} (once per machine, "
                "about a minute)...",
                file=sys.stderr,
                flush=True,
            )
        with exclusive_build_dir(build_dir):
            return cpp_extension.load(
                name=name,
                sources=[str(source)],
                extra_cflags=flags,
                extra_ldflags=["-fopenmp"],
                build_directory=str(build_dir),
                verbose=False,
            )
    except Exception as exc:  # noqa: BLE001 - any build failure means: use the fallback
        warnings.warn(
            f"rgbgrasp.nerf: the C++ {what} could not be built "
            f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); "
            f"falling back to {fallback}. Install a C++ compiler and ninja to get the fast path.",
            RuntimeWarning,
            stacklevel=3,
        )
        return None


def warm_kernels() -> None:
    """Build or load every kernel now (the hash grid's and the MLPs'), so that no fit's time
    includes a one-time build (about a minute each in a fresh checkout). Cheap once done."""
    from .encodings import load_kernel
    from .fused_mlp import load_mlp_kernel

    load_kernel()
    load_mlp_kernel()
