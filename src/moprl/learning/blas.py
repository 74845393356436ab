"""Matrix products for the pinned numerics: numpy's OpenBLAS under torch's autograd.

In the pinned numerics (:mod:`moprl.numerics`) torch's BLAS, Intel's MKL, runs its
``COMPATIBLE`` branch: SSE2 code without FMA, the one branch MKL computes alike on
Intel and AMD processors, and about six times slower on the learner's small matrices
than OpenBLAS's Haswell kernel, which the pinned numerics select on every AVX2 CPU and
which gives the same bits on all of them (one thread, a fixed blocking and reduction
order). The learners' products therefore run here:

* :class:`StackedMatmul` (``(K, B, F) @ (K, F, H)``), the batched learner's layers
  (:mod:`moprl.learning.batched`);
* :class:`OpenBlasLinear`, an ``nn.Linear`` whose product is numpy's, put into the SB3
  policies of the grid (the subtask policies, the SPECTRL-style and flat product
  policies) by :func:`use_openblas`: the same parameters and state-dict keys, so
  stored weights load unchanged; only the rounding of the product differs from
  torch's (float32 either way).

Each computes the gradient with respect to its input only when the input needs one
(the first layer's features do not). Domains keep torch's products (their published
figures, docs/rooms.md, were measured so).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

__all__ = ["OpenBlasLinear", "StackedMatmul", "stacked_affine", "use_openblas"]


def _np(t: torch.Tensor) -> NDArray[np.float32]:
    """A contiguous float32 numpy view (or copy) of ``t``, detached."""
    return np.ascontiguousarray(t.detach().numpy())


class StackedMatmul(torch.autograd.Function):
    """``x @ w`` over a stack, ``(K, B, F) @ (K, F, H) -> (K, B, H)``, forward and
    backward by numpy's OpenBLAS."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(x, w)
        return torch.from_numpy(np.matmul(_np(x), _np(w)))

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor  # type: ignore[override]
                 ) -> tuple[torch.Tensor | None, torch.Tensor]:
        x, w = ctx.saved_tensors
        g = _np(grad)
        wn, xn = w.detach().numpy(), x.detach().numpy()
        dx = torch.from_numpy(np.matmul(g, wn.transpose(0, 2, 1))) \
            if ctx.needs_input_grad[0] else None
        dw = torch.from_numpy(np.matmul(xn.transpose(0, 2, 1), g))
        return dx, dw


def stacked_affine(b: torch.Tensor, x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """``b + x @ w`` per stack slice (``torch.baddbmm``'s result, by
    :class:`StackedMatmul`)."""
    out: torch.Tensor = StackedMatmul.apply(x, w) + b  # type: ignore[no-untyped-call]
    return out


class _LinearProduct(torch.autograd.Function):
    """``x @ weight.T`` for ``x`` of shape ``(..., in)`` and ``weight`` ``(out, in)``."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(x, weight)
        flat = _np(x).reshape(-1, x.shape[-1])
        out = np.matmul(flat, _np(weight).T)
        return torch.from_numpy(out.reshape(*x.shape[:-1], weight.shape[0]))

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor  # type: ignore[override]
                 ) -> tuple[torch.Tensor | None, torch.Tensor]:
        x, weight = ctx.saved_tensors
        g = _np(grad).reshape(-1, weight.shape[0])
        dx = torch.from_numpy(np.matmul(g, _np(weight)).reshape(x.shape)) \
            if ctx.needs_input_grad[0] else None
        dw = torch.from_numpy(np.matmul(g.T, _np(x).reshape(-1, x.shape[-1])))
        return dx, dw


class OpenBlasLinear(nn.Linear):
    """``nn.Linear`` with its product by numpy's OpenBLAS (see the module); made from
    an existing layer by :func:`use_openblas`, never constructed directly."""

    def forward(self, input: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = _LinearProduct.apply(input, self.weight)  # type: ignore[no-untyped-call]
        return out + self.bias if self.bias is not None else out


def use_openblas(module: nn.Module) -> nn.Module:
    """Turn every ``nn.Linear`` inside ``module`` into an :class:`OpenBlasLinear`, in
    place (the same parameter objects, so an optimizer built over them keeps
    working and state dicts keep their keys); returns ``module``."""
    for layer in module.modules():
        if type(layer) is nn.Linear:
            layer.__class__ = OpenBlasLinear
    return module
