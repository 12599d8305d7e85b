"""Speed of every model's training step and of one inference window, at the cpu and paper presets, with the
achieved FLOP rate as a fraction of a large float32 matmul's rate measured in the same run.

Usage: python benchmarks/models_bench.py [--presets cpu,paper] [--models ...] [--batch 32] [--reps 5]
       [--threads N] [--device cpu|cuda]

- Batch of `--batch` random windows of the documented shapes: pose (B, 64, 96), audio (B, 64, 64)
  ("resample"/"strided" alignment; --audio-rows 427 for the "time" alignment), 8 speakers, M = 8.
- cpu preset: one D step and one G step, each `--reps` times after a warm-up, timed separately; the mean
  iteration of the default schedule is reported too. FLOPs from torch.utils.flop_counter on a separate
  (untimed) step of each phase.
- paper preset: ONE real training step per model (a G step), timed; its FLOPs are counted on the meta
  device (the same forward + backward, no data) -- a full-width step takes seconds on 2 cores.
- FLOPs: torch.utils.flop_counter, with the backward of grouped convolutions corrected (torch counts it
  (1 + groups) times too high; see _conv_backward_flops).
- inference: generate() on one 64-frame window (batch 1), median of `--reps`.
Writes benchmarks/results/models.json and prints one line per model and preset.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import pats.models as pm  # noqa: E402


def matmul_rate(device, n=2048, reps=5):
    a, b = torch.randn(n, n, device=device), torch.randn(n, n, device=device)
    a @ b
    sync(device)
    t = time.perf_counter()
    for _ in range(reps):
        a @ b
    sync(device)
    return 2 * n**3 * reps / (time.perf_counter() - t)


def sync(device):
    if str(device).startswith("cuda"):
        torch.cuda.synchronize()


def batch(B, n_speakers, M, audio_rows, device, seed=0):
    g = torch.Generator().manual_seed(seed)
    b = {
        "audio/log_mel_400": torch.randn(B, audio_rows, 64, generator=g),
        "pose/normalize": torch.randn(B, 64, 96, generator=g),
        "style": torch.arange(B) % n_speakers,
        "cluster": torch.randint(0, M, (B, 64), generator=g),
    }
    return {k: v.to(device) for k, v in b.items()}


def _conv_backward_flops(
    grad_out_shape,
    x_shape,
    w_shape,
    _bias,
    _stride,
    _padding,
    _dilation,
    transposed,
    _output_padding,
    _groups,
    output_mask,
    out_shape=None,
    **_,
):
    """torch's formula over-counts grouped convolutions' backward (x (1 + groups)); each requested gradient
    (input, weight) costs one forward convolution, which conv_flop_count counts correctly for groups."""
    from torch.utils.flop_counter import conv_flop_count

    one = conv_flop_count(list(x_shape), list(w_shape), list(grad_out_shape), transposed=transposed)
    return one * (int(bool(output_mask[0])) + int(bool(output_mask[1])))


def flops_of(fn):
    with FlopCounterMode(
        display=False, custom_mapping={torch.ops.aten.convolution_backward: _conv_backward_flops}
    ) as fc:
        fn()
    return fc.get_total_flops()


def _m(name, args):
    """--M for the models that have mixture components (the others take no M)."""
    from pats.models.config import settable

    return {"M": args.M} if "M" in settable(name) else {}


def meta_step_flops(name, n_spk, args, phase):
    """FLOPs of one training step's forward + backward (no optimizer) on the meta device: no compute."""
    import torch.nn.functional as F

    from pats.models.base import gan_loss

    m = pm.build(name, preset="paper", n_speakers=n_spk, device="meta", **_m(name, args))
    m._rng = torch.Generator()
    b = batch(args.batch, n_spk, args.M, args.audio_rows, "meta")
    m.train()

    def step():
        if phase is None:  # classifier
            F.cross_entropy(m(b["pose/normalize"]), b["style"]).backward()
            return
        terms, fake = m.g_losses(b)
        (sum(terms.values()) + gan_loss(m.config.gan, m.D(m.d_input(fake)), 1.0)).backward()

    return flops_of(step)


def timed(fn, device, reps):
    ts = []
    for _ in range(reps):
        sync(device)
        t = time.perf_counter()
        fn()
        sync(device)
        ts.append(time.perf_counter() - t)
    ts.sort()
    return ts[len(ts) // 2]


def bench(name, preset, args, peak):
    n_spk = 25 if name == "classifier" else (1 if name in ("s2g", "cmixgan") else args.speakers)
    m = pm.build(name, preset=preset, n_speakers=n_spk, device=args.device, **_m(name, args))
    b = batch(args.batch, n_spk, args.M, args.audio_rows, args.device)
    n_params = pm.count_parameters(m)
    out = {"model": name, "preset": preset, "params": n_params, "batch": args.batch}
    phases = [None] if name == "classifier" else ["d", "g"]
    if preset == "paper":  # ONE real training step (a G step), timed; its FLOPs counted on the meta device
        ph = phases[-1]
        out[f"flops_step_{ph or 'train'}"] = meta_step_flops(name, n_spk, args, ph)
        out[f"s_step_{ph or 'train'}"] = timed(lambda: m.train_step(b, phase=ph), args.device, 1)
    else:
        for ph in phases:
            key = ph or "train"
            m.train_step(b, phase=ph)  # warm-up
            out[f"flops_step_{key}"] = flops_of(lambda ph=ph: m.train_step(b, phase=ph))
            out[f"s_step_{key}"] = timed(lambda ph=ph: m.train_step(b, phase=ph), args.device, args.reps)
    for k in [k for k in out if k.startswith("s_step_")]:
        ph = k[len("s_step_") :]
        out[f"gflops_per_s_{ph}"] = out[f"flops_step_{ph}"] / out[k] / 1e9
        out[f"fraction_of_matmul_{ph}"] = out[f"flops_step_{ph}"] / out[k] / peak
    if "s_step_d" in out and "s_step_g" in out:
        out["s_iter_mean"] = (out["s_step_d"] + out["s_step_g"]) / 2
    # inference: one window
    one = {k: v[:1] for k, v in b.items()}
    if name == "classifier":
        gen = lambda: m.predict_proba(one["pose/normalize"])  # noqa: E731
    else:
        gen = lambda: m.generate(one["audio/log_mel_400"], one["style"], n_frames=64)  # noqa: E731
    gen()
    out["flops_infer_window"] = flops_of(gen)
    out["s_infer_window"] = timed(gen, args.device, args.reps)
    out["fraction_of_matmul_infer"] = out["flops_infer_window"] / out["s_infer_window"] / peak
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--presets", default="cpu,paper")
    ap.add_argument("--models", default="mixstage,stage,cmixgan,s2g,munit,classifier")
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--speakers", type=int, default=8)
    ap.add_argument("--M", type=int, default=8)
    ap.add_argument("--audio-rows", type=int, default=64)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "models.json"))
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    peak = matmul_rate(args.device)
    rows = []
    for preset in args.presets.split(","):
        for name in args.models.split(","):
            r = bench(name, preset, args, peak)
            rows.append(r)
            steps = " ".join(f"{k[7:]}={v * 1e3:.0f}ms" for k, v in r.items() if k.startswith("s_step_"))
            fr = " ".join(f"{v:.2f}" for k, v in r.items() if k.startswith("fraction_of_matmul_"))
            print(
                f"{preset:5s} {name:10s} params={r['params']:>10,d} {steps} infer={r['s_infer_window'] * 1e3:.1f}ms "
                f"frac_of_matmul={fr}",
                flush=True,
            )
    res = {
        "device": args.device,
        "threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "torch": torch.__version__,
        "platform": platform.platform(),
        "matmul_gflops": peak / 1e9,
        "batch": args.batch,
        "audio_rows": args.audio_rows,
        "speakers": args.speakers,
        "M": args.M,
        "note": "paper preset: one timed G step per model, FLOPs counted on the meta device",
        "results": rows,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=1))
    print(f"matmul {peak / 1e9:.1f} GFLOP/s; wrote {args.out}")


if __name__ == "__main__":
    main()
