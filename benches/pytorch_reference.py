#!/usr/bin/env python3
"""PyTorch side of `baseboost bench forward|train|loss` (run by it when BASEBOOST_PYTHON names a Python).

Environment (benches/requirements.txt): torch==2.15.0 (CPU), torchvision, numpy, tensorboardX and
six (Monodepth2's trainer imports both), and `pip install --no-deps monodepth2==1.0.0` (Niantic's
`networks`, `layers`, `trainer`, `options` as top-level modules). Two threads, float32, as the
machine the Rust side runs on.

    python benches/pytorch_reference.py forward --sizes 192x640,96x320 --reps 7 --warmup 2
    python benches/pytorch_reference.py train --sizes 192x640 --batches 1,4 --reps 5 --warmup 2
    python benches/pytorch_reference.py loss --reps 7 --warmup 2
    python benches/pytorch_reference.py layers --layers 64,64,3,1,1,0,48,160 --reps 7
    python benches/pytorch_reference.py serve

Each case prints one JSON line {"case": ..., "ms": median} on stdout; nothing else goes there.
`serve` is how `baseboost bench` runs it: it reads `CASE REPS` lines on stdin and answers each
with one JSON line {"case": ..., "ms": [one time per repetition], "phases": [...],
"rss_before_mb": ..., "rss_peak_mb": ...} (resident memory before the case's first request and
its peak since, on Linux; null elsewhere), keeping the
networks of a case between requests, so the Rust side can alternate one repetition of PyTorch
with one of its own and both meet the machine in the same state. Case names:
`depth_fwd_HxW`, `depth_fwd_bwd_HxW`, `md2_train_bB_HxW`, `loss_fwd_192x640`,
`loss_fwd_bwd_192x640`, `layer_fwd_bN_CIN,COUT,K,S,P,REFLECT,H,W`, `layer_fwd_bwd_...` and
`sgemm_N` (one N x N x N float32 product).

- forward: MD2's ResnetEncoder(18) + DepthDecoder at 1x3xHxW; eval forward (no grad), and
  train-mode forward + backward of the sum of the four disparity means.
- train: Monodepth2's own `Trainer.process_batch` (frames 0, -1, +1; separate ResNet-18 pose
  net on both pairs; four scales upsampled to full resolution; SSIM + L1 minimum reprojection with
  auto-masking; smoothness), then `zero_grad`, `backward` and the Adam step, exactly the body of
  its `run_epoch` loop. The trainer object is built without its data loaders (no dataset here).
- loss: the Rust `bench loss` case: one 1x3x192x640 target, disparity -> depth, back-projection,
  6 sources each warped with its pose and with its error-induced pose, plus 6 identity terms
  (18 SSIM + L1 candidates), the per-pixel minimum, smoothness; forward and forward + backward.
"""

import argparse
import json
import re
import statistics
import sys
import time
import types
import warnings

import torch
import torch.nn.functional as F

torch.set_num_threads(2)
# torchvision's and Monodepth2's deprecation warnings say nothing about speed.
warnings.simplefilter("ignore")
torch.manual_seed(0)


def emit(case, ms):
    print(json.dumps({"case": case, "ms": round(ms, 3)}), flush=True)


def timed(fn, reps):
    """Times `reps` calls of `fn` (ms each) and collects what each returned (phase times)."""
    times, phases = [], []
    for _ in range(max(reps, 1)):
        t = time.perf_counter()
        phases.append(fn())
        times.append((time.perf_counter() - t) * 1e3)
    return times, phases


def run_batch(names, args):
    """The batch subcommands: each case warmed up, then its median (and its phases' medians)."""
    for name in names:
        fn = case_fn(name)
        if args.warmup:
            timed(fn, args.warmup)
        times, phases = timed(fn, args.reps)
        emit(name, statistics.median(times))
        for k in phases[0] or {}:
            emit(f"{name}.{k}", statistics.median(p[k] for p in phases))


PROC_SELF = "/proc/self"


def reset_peak_rss():
    """Sets the process's peak resident memory (VmHWM) to its current size (Linux 4.0+)."""
    try:
        with open(f"{PROC_SELF}/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def status_mb(key):
    """A `/proc/self/status` memory line (`VmRSS`, `VmHWM`) in MB, or None off Linux."""
    try:
        with open(f"{PROC_SELF}/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def serve():
    """`CASE REPS` per stdin line -> one JSON line with every repetition's time, and the
    process's resident memory when the case was first asked for (before its networks were built)
    and at its peak since then (MB)."""
    cache = {}
    base = {}
    for line in sys.stdin:
        if not line.strip():
            continue
        name, reps = line.split()
        if name not in cache:
            reset_peak_rss()
            base[name] = status_mb("VmRSS")
            cache[name] = case_fn(name)
        times, phases = timed(cache[name], int(reps))
        answer = {"case": name, "ms": times, "phases": phases}
        answer.update(rss_before_mb=base[name], rss_peak_mb=status_mb("VmHWM"))
        print(json.dumps(answer), flush=True)


def sizes(s):
    return [tuple(int(v) for v in hw.split("x")) for hw in s.split(",") if hw]


def depth_net():
    import networks

    enc = networks.ResnetEncoder(18, False)
    dec = networks.DepthDecoder(enc.num_ch_enc, range(4))
    return enc, dec


def depth_case(backward, h, w):
    """MD2's depth network at 1x3xHxW: eval forward, or train-mode forward + backward of the sum
    of the four disparity means."""
    enc, dec = depth_net()
    x = torch.rand(1, 3, h, w)
    if not backward:
        enc.eval()
        dec.eval()

        def fwd():
            with torch.no_grad():
                out = dec(enc(x))
                sum(out[("disp", s)].sum() for s in range(4)).item()

        return fwd
    enc.train()
    dec.train()

    def fwd_bwd():
        out = dec(enc(x))
        loss = sum(out[("disp", s)].mean() for s in range(4))
        enc.zero_grad()
        dec.zero_grad()
        loss.backward()
        enc.encoder.conv1.weight.grad.sum().item()

    return fwd_bwd


def md2_trainer(h, w, batch):
    """Monodepth2's Trainer with its models, losses and optimiser, minus data loading."""
    import networks
    from layers import SSIM, BackprojectDepth, Project3D
    from options import MonodepthOptions

    # The pip package ships trainer.py without its `datasets` package, which only the skipped
    # data-loader setup in Trainer.__init__ uses, and it imports IPython's `embed` unused.
    sys.modules.setdefault("datasets", types.ModuleType("datasets"))
    ipython = types.ModuleType("IPython")
    ipython.embed = lambda *a, **k: None
    sys.modules.setdefault("IPython", ipython)
    from trainer import Trainer

    # compute_losses moves its auto-masking noise with a hard-coded `.cuda()`; on a CPU-only
    # machine that is the identity.
    torch.Tensor.cuda = lambda self, *a, **k: self

    opt = MonodepthOptions().parser.parse_args(
        ["--height", str(h), "--width", str(w), "--batch_size", str(batch), "--no_cuda"]
    )
    t = Trainer.__new__(Trainer)
    t.opt = opt
    t.device = torch.device("cpu")
    t.num_scales = len(opt.scales)
    t.num_input_frames = len(opt.frame_ids)
    t.num_pose_frames = 2
    t.use_pose_net = True
    t.models = {
        "encoder": networks.ResnetEncoder(opt.num_layers, False),
    }
    t.models["depth"] = networks.DepthDecoder(t.models["encoder"].num_ch_enc, opt.scales)
    t.models["pose_encoder"] = networks.ResnetEncoder(opt.num_layers, False, num_input_images=2)
    t.models["pose"] = networks.PoseDecoder(
        t.models["pose_encoder"].num_ch_enc, num_input_features=1, num_frames_to_predict_for=2
    )
    params = [p for m in t.models.values() for p in m.parameters()]
    t.model_optimizer = torch.optim.Adam(params, opt.learning_rate)
    t.ssim = SSIM()
    t.backproject_depth = {}
    t.project_3d = {}
    for s in opt.scales:
        hs, ws = h // 2**s, w // 2**s
        t.backproject_depth[s] = BackprojectDepth(batch, hs, ws)
        t.project_3d[s] = Project3D(batch, hs, ws)
    for m in t.models.values():
        m.train()
    return t


def md2_inputs(h, w, batch):
    """One batch as MonoDataset returns it: colours at four scales, K and inv_K per scale."""
    k = torch.tensor(
        [[0.58 * w, 0, 0.5 * w, 0], [0, 1.92 * h, 0.5 * h, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
        dtype=torch.float32,
    )
    inputs = {}
    for f in (0, -1, 1):
        full = torch.rand(batch, 3, h, w)
        for s in range(4):
            img = full if s == 0 else F.interpolate(full, scale_factor=1 / 2**s, mode="area")
            inputs[("color", f, s)] = img
            inputs[("color_aug", f, s)] = img
    for s in range(4):
        ks = k.clone()
        ks[:2] /= 2**s
        inputs[("K", s)] = ks.expand(batch, 4, 4).clone()
        inputs[("inv_K", s)] = torch.linalg.inv(ks).expand(batch, 4, 4).clone()
    return inputs


def train_case(batch, h, w):
    """One Monodepth2 training step; returns its phases (ms): depth + pose + loss forward,
    backward (zero_grad included), Adam step."""
    t = md2_trainer(h, w, batch)
    inputs = md2_inputs(h, w, batch)

    def step():
        t0 = time.perf_counter()
        _, losses = t.process_batch(dict(inputs))
        t1 = time.perf_counter()
        t.model_optimizer.zero_grad()
        losses["loss"].backward()
        t2 = time.perf_counter()
        t.model_optimizer.step()
        t3 = time.perf_counter()
        return {"forward": (t1 - t0) * 1e3, "backward": (t2 - t1) * 1e3, "optimizer": (t3 - t2) * 1e3}

    return step


def loss_case(backward):
    """The Rust `bench loss` case with MD2's layers: 6 sources, each warped with its pose and with
    the error-induced pose (translation / 5.5, detached), plus its identity term: 18 candidates."""
    from layers import SSIM, BackprojectDepth, Project3D, get_smooth_loss, transformation_from_parameters

    ssim = SSIM()
    h, w = 192, 640
    offsets = [3, -3, 2, -2, 1, -1]
    k = torch.tensor(
        [[[0.58 * w, 0, 0.5 * w, 0], [0, 1.92 * h, 0.5 * h, 0], [0, 0, 1, 0], [0, 0, 0, 1]]]
    )
    inv_k = torch.linalg.inv(k)
    backproject, project = BackprojectDepth(1, h, w), Project3D(1, h, w)
    target = torch.rand(1, 3, h, w)
    sources = [torch.rand(1, 3, h, w) for _ in offsets]
    disp0 = torch.rand(1, 1, h, w) * 0.5 + 0.05
    poses0 = [
        (torch.rand(1, 1, 1, 3) * 0.02 - 0.01, torch.rand(1, 1, 1, 3) * 0.2 - 0.1) for _ in offsets
    ]

    def error(pred):
        return 0.85 * ssim(pred, target).mean(1, True) + 0.15 * (pred - target).abs().mean(1, True)

    def warp(src, cam, t):
        grid = project(cam, k, t)
        return F.grid_sample(src, grid, padding_mode="border", align_corners=True)

    def loss(grad):
        disp = disp0.clone().requires_grad_(grad)
        poses = [(a.clone().requires_grad_(grad), t.clone().requires_grad_(grad)) for a, t in poses0]
        depth = 1 / (disp * (10 - 0.01) + 0.01)
        cam = backproject(depth, inv_k)
        cands = []
        for off, src, (aa, tr) in zip(offsets, sources, poses):
            t = transformation_from_parameters(aa[:, 0], tr[:, 0], invert=off < 0)
            t_err = transformation_from_parameters(aa[:, 0], tr[:, 0] / 5.5, invert=off < 0).detach()
            cands += [error(warp(src, cam, t)), error(warp(src, cam, t_err))]
            cands.append(error(src) + torch.randn(1, 1, h, w) * 1e-5)
        out = torch.cat(cands, 1).min(dim=1)[0].mean()
        out = out + 1e-3 * get_smooth_loss(disp / disp.mean((2, 3), True), target)
        if grad:
            out.backward()
            disp.grad.sum().item()
        else:
            out.item()

    def fwd():
        with torch.no_grad():
            loss(False)

    return (lambda: loss(True)) if backward else fwd


def layer_case(backward, n, spec):
    """One convolution `cin,cout,k,s,p,reflect,h,w` (as `baseboost bench layers`) on n images."""
    ci, co, k, s, p, reflect, h, w = (int(v) for v in spec.split(","))
    x = torch.rand(n, ci, h, w) * 2 - 1
    wt = torch.rand(co, ci, k, k) * 2 - 1
    b = torch.zeros(co) if reflect else None

    def conv(x, wt):
        if reflect:
            return F.conv2d(F.pad(x, (p, p, p, p), mode="reflect"), wt, b, stride=s)
        return F.conv2d(x, wt, b, stride=s, padding=p)

    def fwd():
        with torch.no_grad():
            conv(x, wt).sum().item()

    xg, wg = x.clone().requires_grad_(), wt.clone().requires_grad_()

    def fwd_bwd():
        gx, gw = torch.autograd.grad(conv(xg, wg).sum(), (xg, wg))
        (gx.sum() + gw.sum()).item()

    return fwd_bwd if backward else fwd


def sgemm_case(n):
    """One n x n x n float32 product: the machine's product rate on these threads."""
    a, b = torch.rand(n, n), torch.rand(n, n)

    def mm():
        torch.mm(a, b)[0, 0].item()

    return mm


def case_fn(name):
    """The callable of case `name`: one call is one repetition."""
    if m := re.fullmatch(r"sgemm_(\d+)", name):
        return sgemm_case(int(m[1]))
    if m := re.fullmatch(r"depth_(fwd|fwd_bwd)_(\d+)x(\d+)", name):
        return depth_case(m[1] == "fwd_bwd", int(m[2]), int(m[3]))
    if m := re.fullmatch(r"md2_train_b(\d+)_(\d+)x(\d+)", name):
        return train_case(int(m[1]), int(m[2]), int(m[3]))
    if m := re.fullmatch(r"loss_(fwd|fwd_bwd)_192x640", name):
        return loss_case(m[1] == "fwd_bwd")
    if m := re.fullmatch(r"layer_(fwd|fwd_bwd)_b(\d+)_([\d,]+)", name):
        return layer_case(m[1] == "fwd_bwd", int(m[2]), m[3])
    sys.exit(f"pytorch_reference.py: unknown case {name!r}")


def case_names(args):
    """The cases of a batch subcommand."""
    szs = [f"{h}x{w}" for h, w in sizes(args.sizes)]
    batches = [b for b in args.batches.split(",") if b]
    if args.what == "forward":
        return [f"depth_{m}_{s}" for s in szs for m in ("fwd", "fwd_bwd")]
    if args.what == "train":
        return [f"md2_train_b{b}_{s}" for s in szs for b in batches]
    if args.what == "loss":
        return ["loss_fwd_192x640", "loss_fwd_bwd_192x640"]
    specs = [l for l in args.layers.split(";") if l]
    return [f"layer_{m}_b{batches[0]}_{spec}" for spec in specs for m in ("fwd", "fwd_bwd")]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("what", choices=["forward", "train", "loss", "layers", "serve"])
    p.add_argument("--sizes", default="192x640,96x320")
    p.add_argument("--batches", default="1,4")
    p.add_argument("--layers", default="")
    p.add_argument("--reps", type=int, default=7)
    p.add_argument("--warmup", type=int, default=2)
    args = p.parse_args()
    if args.what == "serve":
        serve()
    else:
        run_batch(case_names(args), args)


if __name__ == "__main__":
    sys.exit(main())
