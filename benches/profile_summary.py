#!/usr/bin/env python3
"""Groups a `perf` profile of a training step by kind of work (self time per symbol).

    perf record -e cpu-clock -F 499 -o step.data -- \\
        target/release/baseboost bench train --only "MD2 mono step, 1x3x192x640" --reps 5 --warmup 2
    BASEBOOST_KERNELS=burn perf record ... -o step_burn.data -- (the same command)
    python3 benches/profile_summary.py step_burn.data step.data

The whole process is sampled (network initialisation and data loading included; they are
their own rows). Symbols are matched in order; the first pattern that fits names the row.
gemm is all but only convolutions here (the warps' 4x4 matrix products are a rounding error).
"""

import re
import subprocess
import sys

CATEGORIES = [
    ("gemm (convolution products)", r"gemm_|gemm::"),
    ("im2col / col2im (kernels crate)", r"kernels::conv_cpu"),
    ("burn-flex convolution (im2col, layout)", r"burn_flex::ops::(conv|conv_transpose|conv_common)"),
    ("grid sampling", r"grid_sample"),
    ("pooling (SSIM, max pool)", r"burn_flex::ops::pool|avg_pool|max_pool"),
    ("interpolation (upsampling)", r"interpolate"),
    ("reductions (BN statistics, means, min)", r"burn_flex::ops::reduce|sum_dim|mean_dim|argmin|min_dim"),
    ("masks, comparisons (ReLU/ELU backward, min)", r"burn_flex::ops::(mask|comparison)"),
    ("element-wise arithmetic", r"burn_flex::ops::(binary|unary|activation|float)|burn_flex::zip|macerator|expf|logf|__exp|__log"),
    ("copies, slices, cat, layout", r"copy_2d_tiled|burn_flex::tensor|burn_flex::ops::(slice|cat|expand|repeat|flip|gather_scatter)|__memmove|__memcpy"),
    ("zero-filling, allocation, page faults", r"__memset|malloc|_int_free|cfree|page_fault|clear_page|do_anonymous_page"),
    ("threads (rayon, scheduler)", r"rayon|sched|futex|finish_task_switch|spin_unlock"),
    ("data loading, random init", r"data::|rand::|chacha|TensorData::random|ElementRandom|png::|fdeflate|__cos|__sin"),
    ("autodiff graph", r"burn_autodiff"),
    ("closures inside burn-flex ops (unnamed)", r"call_mut|call_once"),
]


def profile(path):
    out = subprocess.run(
        ["perf", "report", "-i", path, "--no-children", "--sort", "symbol", "--stdio"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    rows = {}
    for line in out.splitlines():
        m = re.match(r"\s*([\d.]+)%\s+\[[.k]\]\s+(.*\S)", line)
        if not m:
            continue
        pct, sym = float(m.group(1)), m.group(2)
        name = next((n for n, pat in CATEGORIES if re.search(pat, sym)), "other")
        rows[name] = rows.get(name, 0.0) + pct
    return rows


def main():
    paths = sys.argv[1:]
    if not paths:
        sys.exit(__doc__)
    tables = [profile(p) for p in paths]
    names = [n for n, _ in CATEGORIES] + ["other"]
    print("| work | " + " | ".join(paths) + " |")
    print("|---|" + "---|" * len(paths))
    for n in names:
        print(f"| {n} | " + " | ".join(f"{t.get(n, 0.0):.1f}%" for t in tables) + " |")


if __name__ == "__main__":
    main()
