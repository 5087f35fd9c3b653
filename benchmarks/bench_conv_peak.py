"""How close does the encoder's training step come to this CPU's arithmetic peak?

    python benchmarks/bench_conv_peak.py [--threads 2] [--batch 134]

Times, in one process, a large fp32 matrix product (the CPU's practical peak through MKL) and
the forward and backward pass of each of the paper encoder's five convolutions at 64 px, with
the batch of one training step (64 pairs plus the anchors: 134 images), channels_last as in
training. Prints GFLOP/s per layer and writes ``benchmarks/results/conv-peak.json``. If the
convolutions already run near the matrix product's rate, only fewer FLOPs (or lower-precision
hardware such as AMX) can make the encoder train faster.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import torch
from torch import nn

from b2m.models.checkpoint import write_json
from b2m.models.common import trunk_strides


def _median_s(fn, reps: int) -> float:
    fn()
    fn()  # warm-up: oneDNN picks and caches its kernels on the first calls
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return sorted(times)[len(times) // 2]


def _cpu() -> str:
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.machine()
    name = next((ln.split(":", 1)[1].strip() for ln in info.splitlines() if ln.startswith("model name")), "?")
    return f"{name}, {'with' if ' amx_bf16' in info else 'without'} AMX"


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--batch", type=int, default=134)
    p.add_argument("--reps", type=int, default=10)
    p.add_argument("--image-size", type=int, default=64)
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/conv-peak.json"))
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)

    n = 2048
    x, y = torch.rand(n, n), torch.rand(n, n)
    sgemm = 2 * n**3 / _median_s(lambda: x @ y, a.reps) / 1e9
    print(f"sgemm {n}x{n}, {a.threads} threads: {sgemm:.0f} GFLOP/s")

    layers = []
    chans = [3, 64, 64, 64, 64, 8]
    size = a.image_size
    for cin, cout, stride in zip(chans[:-1], chans[1:], trunk_strides(a.image_size)):
        conv = nn.Conv2d(cin, cout, 3, stride=stride).to(memory_format=torch.channels_last)
        # the first layer's input is the image, which needs no gradient
        inp = torch.rand(a.batch, cin, size, size).contiguous(memory_format=torch.channels_last).requires_grad_(cin != 3)
        out = conv(inp)
        grad = torch.ones_like(out)
        fwd = _median_s(lambda: conv(inp), a.reps)
        both = _median_s(lambda: conv(inp).backward(grad), a.reps)
        s_out = out.shape[-1]
        flops = 2 * a.batch * s_out * s_out * cout * cin * 9
        bwd_flops = flops * (2 if cin != 3 else 1)  # weight gradient, plus the input gradient past the first layer
        row = {"layer": f"{cin}->{cout}, {size}->{s_out} px, stride {stride}", "forward_ms": 1e3 * fwd,
               "backward_ms": 1e3 * (both - fwd), "forward_gflops": flops / fwd / 1e9,
               "backward_gflops": bwd_flops / (both - fwd) / 1e9}
        layers.append(row)
        print(f"{row['layer']}: forward {row['forward_ms']:.1f} ms ({row['forward_gflops']:.0f} GFLOP/s), "
              f"backward {row['backward_ms']:.1f} ms ({row['backward_gflops']:.0f} GFLOP/s)", flush=True)
        size = s_out
    total = sum(r["forward_ms"] + r["backward_ms"] for r in layers)
    print(f"convolutions of one training step: {total:.0f} ms")
    write_json(a.out, {"threads": a.threads, "batch": a.batch, "image_size": a.image_size,
                       "cpu": _cpu(), "torch": torch.__version__,
                       "sgemm_gflops": sgemm, "layers": layers, "conv_step_ms": total})


if __name__ == "__main__":
    main()
