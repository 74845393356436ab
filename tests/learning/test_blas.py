"""moprl.learning.blas: numpy's OpenBLAS products under autograd compute what torch's
compute (to float32 rounding), and the SB3 policies carry them without any change to
their weights."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from torch import nn  # noqa: E402

from moprl.learning.blas import OpenBlasLinear, StackedMatmul, use_openblas  # noqa: E402
from moprl.learning.config import PpoConfig  # noqa: E402
from moprl.learning.ppo import make_policy, observation_space  # noqa: E402
from moprl.subtasks import builtin_set  # noqa: E402
from moprl.world import load_world  # noqa: E402


@pytest.mark.parametrize("needs_x", [True, False])
def test_numpy_matrix_product_and_its_gradients_are_torch_s(needs_x: bool) -> None:
    """``StackedMatmul`` (OpenBLAS) computes ``torch.bmm``'s product and gradients (to float32
    rounding), and no gradient for an input that needs none."""
    gen = torch.Generator().manual_seed(1)
    x0, w0 = torch.randn(3, 7, 5, generator=gen), torch.randn(3, 5, 4, generator=gen)
    g = torch.randn(3, 7, 4, generator=gen)
    x, w = x0.clone().requires_grad_(needs_x), w0.clone().requires_grad_(True)
    xr, wr = x0.clone().requires_grad_(needs_x), w0.clone().requires_grad_(True)
    out = StackedMatmul.apply(x, w)
    ref = torch.bmm(xr, wr)
    assert torch.allclose(out, ref, atol=1e-5)
    (out * g).sum().backward()
    (ref * g).sum().backward()
    assert w.grad is not None and wr.grad is not None
    assert torch.allclose(w.grad, wr.grad, atol=1e-5)
    if needs_x:
        assert x.grad is not None and xr.grad is not None
        assert torch.allclose(x.grad, xr.grad, atol=1e-5)
    else:
        assert x.grad is None
    # strided inputs (a transposed view) give the same product
    xt = x0.transpose(1, 2).contiguous().transpose(1, 2)
    assert torch.allclose(StackedMatmul.apply(xt, w0), torch.bmm(x0, w0), atol=1e-5)


@pytest.mark.parametrize("shape", [(7, 5), (2, 3, 5)])
def test_openblas_linear_is_nn_linear(shape: tuple[int, ...]) -> None:
    """The same outputs and gradients as ``nn.Linear`` on any leading dimensions."""
    torch.manual_seed(0)
    ref = nn.Linear(5, 4)
    ours = nn.Linear(5, 4)
    ours.load_state_dict(ref.state_dict())
    use_openblas(ours)
    assert isinstance(ours, OpenBlasLinear) and list(ours.state_dict()) == ["weight", "bias"]
    x = torch.randn(*shape)
    xa, xb = x.clone().requires_grad_(True), x.clone().requires_grad_(True)
    ya, yb = ours(xa), ref(xb)
    assert ya.shape == yb.shape and torch.allclose(ya, yb, atol=1e-5)
    g = torch.randn(ya.shape)
    (ya * g).sum().backward()
    (yb * g).sum().backward()
    for a, b in ((xa.grad, xb.grad), (ours.weight.grad, ref.weight.grad),
                 (ours.bias.grad, ref.bias.grad)):
        assert a is not None and b is not None and torch.allclose(a, b, atol=1e-5)


def test_policies_use_it_and_load_plain_weights() -> None:
    """``make_policy``'s network runs on OpenBLAS, keeps SB3's state-dict keys, and
    gives a plain torch policy's action probabilities with the same weights."""
    world = load_world("four-rooms")
    sub = next(s for s in builtin_set("four-rooms/small", world) if s.name == "d1->p")
    policy = make_policy(world, sub, PpoConfig())
    layers = [m for m in policy.modules() if isinstance(m, nn.Linear)]
    assert layers and all(isinstance(m, OpenBlasLinear) for m in layers)
    plain = make_policy(world, sub, PpoConfig())
    for m in plain.modules():
        if isinstance(m, OpenBlasLinear):
            m.__class__ = nn.Linear
    plain.load_state_dict(policy.state_dict())
    assert list(plain.state_dict()) == list(policy.state_dict())
    space = observation_space(sub)
    obs = torch.as_tensor(space.sample()[None].repeat(8, 0), dtype=torch.float32)
    with torch.no_grad():
        a = policy.get_distribution(obs).distribution.probs
        b = plain.get_distribution(obs).distribution.probs
    assert torch.allclose(a, b, atol=1e-5)
