"""The fused MLP kernel: the same function and gradients as PyTorch's layers, deterministic
across thread counts, NaN-preserving, and clear errors where it does not apply."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from rgbgrasp_agent.nerf import fused_mlp
from rgbgrasp_agent.nerf.fields import FieldConfig, NerfField, mlp
from rgbgrasp_agent.nerf.fused_mlp import load_mlp_kernel, run_mlp
from rgbgrasp_agent.nerf.views import Box


@pytest.fixture(scope="module")
def mlp_kernel():
    k = load_mlp_kernel()
    if k is None:
        pytest.skip("fused MLP kernel not available on this machine")
    return k


def _grads(net: nn.Sequential, x: torch.Tensor, g: torch.Tensor, backend: str):
    net.zero_grad()
    x = x.clone().requires_grad_(True)
    y = run_mlp(net, x, backend)
    (y * g).sum().backward()
    return y.detach(), [x.grad] + [p.grad.clone() for p in net.parameters()]


# (rows, in, hidden, hidden layers, out): the fields' shapes (density 24-32-16, colour
# 31-32-32-3, proposal 10-16-1), a row count that fills no block or chunk evenly, one row, a
# single linear layer, the widest supported layer.
SHAPES = [
    (2500, 24, 32, 1, 16),
    (2500, 31, 32, 2, 3),
    (2500, 10, 16, 1, 1),
    (1, 5, 8, 1, 2),
    (37, 7, 9, 0, 5),
    (300, 64, 64, 2, 64),
]


@pytest.mark.parametrize("shape", SHAPES)
def test_fused_mlp_matches_pytorch_layers(mlp_kernel, shape):
    n, i, h, layers, o = shape
    torch.manual_seed(0)
    net = mlp(i, h, layers, o)
    x, g = torch.randn(n, i), torch.randn(n, o)
    y_ref, grads_ref = _grads(net, x, g, "torch")
    y, grads = _grads(net, x, g, "cpp")
    torch.testing.assert_close(y, y_ref, rtol=1e-5, atol=1e-5)
    for got, want in zip(grads, grads_ref, strict=True):
        torch.testing.assert_close(got, want, rtol=1e-4, atol=1e-4)


def test_fused_mlp_gradients_do_not_depend_on_the_thread_count(mlp_kernel):
    torch.manual_seed(1)
    net = mlp(24, 32, 1, 16)
    x, g = torch.randn(5000, 24), torch.randn(5000, 16)
    before = torch.get_num_threads()
    results = []
    try:
        for threads in (1, 2):
            torch.set_num_threads(threads)
            results.append(_grads(net, x, g, "cpp"))
    finally:
        torch.set_num_threads(before)
    (y1, g1), (y2, g2) = results
    assert torch.equal(y1, y2)
    assert all(torch.equal(a, b) for a, b in zip(g1, g2, strict=True))


def test_fused_mlp_keeps_nan_like_relu(mlp_kernel):
    net = mlp(4, 8, 2, 3)
    x = torch.randn(10, 4)
    x[3, 1] = float("nan")
    y = run_mlp(net, x, "cpp")
    assert torch.isnan(y[3]).all() and torch.isfinite(y[torch.arange(10) != 3]).all()


def test_fused_mlp_input_gradient_only_when_asked(mlp_kernel):
    net = mlp(6, 8, 1, 2)
    x = torch.randn(20, 6)  # no grad wanted for the input
    run_mlp(net, x, "cpp").sum().backward()
    assert x.grad is None and all(p.grad is not None for p in net.parameters())


def test_field_runs_the_kernel_and_pytorch_alike(mlp_kernel, workspace):
    box = Box.around(workspace)
    fields = [
        NerfField(FieldConfig(), box, torch.Generator().manual_seed(0), mlp_backend=b)
        for b in ("torch", "cpp")
    ]
    fields[1].load_state_dict(fields[0].state_dict())
    lo, hi = (torch.tensor(v, dtype=torch.float32) for v in (workspace.lower, workspace.upper))
    x = lo + torch.rand(500, 3) * (hi - lo)
    d = torch.nn.functional.normalize(torch.randn(500, 3), dim=-1)
    (s0, c0), (s1, c1) = (f(x, d) for f in fields)
    torch.testing.assert_close(s1, s0, rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(c1, c0, rtol=1e-4, atol=1e-6)


def test_other_layouts_and_widths_are_refused(mlp_kernel):
    with pytest.raises(ValueError, match="Linear/ReLU"):
        run_mlp(nn.Sequential(nn.Linear(3, 4), nn.Tanh(), nn.Linear(4, 1)), torch.randn(2, 3))
    with pytest.raises(RuntimeError, match="at most 64 units wide"):
        run_mlp(mlp(3, 65, 1, 1), torch.randn(2, 3), "cpp")


def test_other_inputs_take_pytorch(mlp_kernel):
    assert not fused_mlp.uses_kernel(torch.randn(2, 3, dtype=torch.float64), "auto")
    assert not fused_mlp.uses_kernel(torch.randn(2, 3), "torch")
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert not fused_mlp.uses_kernel(torch.randn(2, 3), "auto")


def test_cpp_backend_without_kernel_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(fused_mlp, "load_mlp_kernel", lambda: None)
    with pytest.raises(RuntimeError, match="could not be built"):
        run_mlp(mlp(3, 4, 1, 1), torch.randn(2, 3), "cpp")
    assert run_mlp(mlp(3, 4, 1, 1), torch.randn(2, 3), "auto").shape == (2, 1)


def test_an_unknown_backend_is_named(workspace):
    with pytest.raises(ValueError, match="unknown mlp_backend 'fast'"):
        NerfField(FieldConfig(), Box.around(workspace), mlp_backend="fast")
