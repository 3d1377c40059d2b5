"""The matrix-product roofline of a function: the time its matrix products alone would take on this machine.

Every ``mm``/``addmm``/``bmm``/``baddbmm`` the function dispatches (forward and backward) is recorded with its
shapes; each distinct call is then timed alone, in fp32 and in bf16, at the thread count in force. The sum over
calls is the function's roofline: what it would cost if nothing but its matrix products ran, each at the rate
this machine reaches at that shape. FLOPs are counted from the shapes (2 per multiply-add).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable

import torch
from torch.utils._python_dispatch import TorchDispatchMode

_aten = torch.ops.aten
# op -> index of the first matrix operand (addmm and baddbmm take the bias first)
PRODUCTS = {_aten.mm.default: 0, _aten.addmm.default: 1, _aten.bmm.default: 0, _aten.baddbmm.default: 1}


class _Recorder(TorchDispatchMode):
    def __init__(self) -> None:
        super().__init__()
        self.calls: Counter = Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        if func in PRODUCTS:
            shapes = tuple(tuple(a.shape) if isinstance(a, torch.Tensor) else a for a in args)
            self.calls[(func, shapes)] += 1
        return func(*args, **(kwargs or {}))


def flops(func, shapes) -> int:
    a, b = shapes[PRODUCTS[func]], shapes[PRODUCTS[func] + 1]
    batch = a[0] if len(a) == 3 else 1
    return 2 * batch * a[-2] * a[-1] * b[-1]


def _seconds(func, shapes, dtype: torch.dtype, repeats: int) -> float:
    args = [torch.randn(s, dtype=dtype) if isinstance(s, tuple) else s for s in shapes]
    for _ in range(max(5, repeats // 10)):
        func(*args)
    best = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(repeats):
            func(*args)
        best = min(best, (time.perf_counter() - start) / repeats)
    return best


def roofline(fn: Callable[[], object], repeats: int = 200) -> dict:
    """Runs ``fn`` once under the recorder, then times its matrix products; returns FLOPs and roofline
    seconds per call of ``fn`` (fp32 and bf16) and the calls, largest first."""
    recorder = _Recorder()
    with recorder:
        fn()
    rows, total = [], {"flops": 0, "fp32_s": 0.0, "bf16_s": 0.0}
    for (func, shapes), count in sorted(recorder.calls.items(), key=lambda kv: -flops(*kv[0]) * kv[1]):
        f = flops(func, shapes)
        t32, t16 = (_seconds(func, shapes, dt, repeats) for dt in (torch.float32, torch.bfloat16))
        total["flops"] += f * count
        total["fp32_s"] += t32 * count
        total["bf16_s"] += t16 * count
        rows.append({"op": func.__name__.split(".")[0], "shapes": [list(s) if isinstance(s, tuple) else s
                                                                   for s in shapes],
                     "count": count, "mflop": round(f / 1e6, 3), "fp32_gflop_s": round(f / t32 / 1e9, 1),
                     "bf16_gflop_s": round(f / t16 / 1e9, 1)})
    return {**total, "products": rows}
