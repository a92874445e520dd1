"""``python -m sane.segmentation.train``: train the range-image segmenter (on the CPU by default).

    python -m sane.segmentation.train --data DIR [--data DIR2 ...] [--synthetic N] \\
        --loss ce|denoise --out FILE [--steps S | --epochs E] [--seed 0] [--lr 2e-3] [--batch 4]

Real frames come from ``sane.io.load_dataset`` (targets only inside camera 2's image, where KITTI
labels exist); synthetic frames from ``sane.synthetic`` are labelled all around, so their crops are
taken at any azimuth. Each batch item is drawn from the real frames with probability
``--real-fraction`` and from the synthetic ones otherwise. The learning rate follows a warm-up and
a cosine decay over the run; ``--minutes`` caps the wall time, the schedule then decays over
whichever of steps and minutes ends first (faster, but no longer bit-reproducible).

``--checkpoint FILE`` writes the whole training state there every ``--checkpoint-every`` steps and
resumes from it when it exists: a killed run started again with the same command ends with the
very weights an uninterrupted one gives (on the CPU, without ``--minutes``). ``--device`` trains
on cpu (the default), cuda, or auto (cuda when torch sees one); the file always holds CPU tensors.

The platform trains through ``train_model`` (frames in, model file bytes out; see spec.py for its
settings and checkpoint.py for what a checkpoint holds).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import shlex
import sys
import time
from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from sane.errors import InputError, SaneError
from sane.io import load_dataset
from sane.segmentation.checkpoint import data_fingerprint, pack, restore
from sane.segmentation.dataset import (
    CROP_COLS,
    DEFAULT_COLS,
    RANGE_REF,
    Augment,
    Sample,
    make_sample,
    training_batch,
)
from sane.segmentation.modelfile import file_version, load_model, model_bytes, save_model, write_atomic
from sane.segmentation.network import RangeUNet
from sane.segmentation.spec import DEVICES, TrainSpec, resolve_device
from sane.segmentation.weights import DEFAULT_PARAMS
from sane.synthetic import SyntheticConfig, make_scene


def real_samples(dirs, loss: str, params: dict) -> list[Sample]:
    """Samples of every frame with points, labels and a calibration in the given folders."""
    out = []
    for d in dirs:
        for scene in load_dataset(d):
            for frame in scene.frames:
                if frame.calib is None:
                    continue
                out.append(make_sample(frame, loss, params, use_calib=True))
                frame.drop_points()
    return out


# Every other synthetic frame is a street crowded with pedestrians and cyclists: the default street
# gives them ~1 % of the object points, too few for the classes to be learnt in a short CPU run.
CROWDED = {"n_cars": 8, "n_pedestrians": 24, "n_cyclists": 10}


def synthetic_samples(n: int, seed: int, loss: str, params: dict, progress: bool = True) -> list[Sample]:
    """``n`` independent synthetic frames (one scene each, seeds derived from ``seed``)."""
    if n <= 0:
        return []
    out = []
    for i in tqdm(range(n), desc="synthetic scenes", disable=not progress, leave=False):
        extra = CROWDED if i % 2 else {}
        scene = make_scene(SyntheticConfig(seed=1_000_003 * (seed + 1) + i, n_frames=1, **extra))
        for frame in scene.frames:
            s = make_sample(frame, loss, params, use_calib=False)
            s.name = f"synthetic/{i}"
            out.append(s)
    return out


def class_weights(samples: list[Sample], power: float = 0.5, cap: float = 20.0) -> np.ndarray:
    """(4,) loss multiplier per target class. Background and the commonest object class keep 1;
    every rarer object class gets (commonest class's points / its points) ** power, capped.
    Pedestrians and cyclists are a few percent of the foreground points: unweighted, a short run
    learns to call them vehicles or background. The foreground / background balance is left to
    the loss (Algorithm 1's weights), which was measured with it."""
    counts = np.zeros(4, dtype=np.float64)
    for s in samples:
        t = s.targets[(s.targets >= 0) & (s.targets < 4)]
        counts += np.bincount(t, minlength=4)[:4]
    out = np.ones(4, dtype=np.float64)
    fg = counts[1:]
    if power > 0 and fg.max() > 0:
        present = fg > 0
        out[1:][present] = np.minimum((fg.max() / fg[present]) ** power, cap)
    return out.astype(np.float32)


def lr_at(progress: float, warmup: float = 0.05) -> float:
    """Learning-rate factor: linear warm-up, then cosine decay to 2 % at progress 1."""
    if progress < warmup:
        return (progress + 1e-3) / warmup
    t = min(1.0, (progress - warmup) / (1.0 - warmup))
    return 0.02 + 0.98 * 0.5 * (1.0 + np.cos(np.pi * t))


def train(real: list[Sample], synth: list[Sample], *, steps: int, batch: int = 4, lr: float = 2e-3,
          seed: int = 0, real_fraction: float = 0.5, minutes: float | None = None,
          widths=(16, 32, 48, 64), cols: int = DEFAULT_COLS, crop_cols: int = CROP_COLS,
          aug: Augment | None = None, progress: bool = True, log=None,
          range_ref: float = RANGE_REF, class_weight: np.ndarray | None = None,
          all_around: list[bool] | None = None, device: str = "cpu", checkpoint=None,
          checkpoint_every: int = 100, resume: bytes | None = None, identity: dict | None = None,
          on_step=None) -> tuple[RangeUNet, dict]:
    """Train a fresh network; returns it (eval mode, on ``device``) and a small record of the run.

    ``all_around[i]``: real frame i is labelled all around (no camera), so it is cropped at any
    azimuth (default: by name, as synthetic frames). ``checkpoint(blob, step)`` is called every
    ``checkpoint_every`` steps; ``resume=blob`` continues such a run, bit-identically on the CPU
    at one torch thread without ``minutes``; ``identity`` (extra settings the data was made with) must match too.
    ``on_step(step, steps, loss)`` follows the progress."""
    if not real and not synth:
        raise InputError("no training frames: give --data folders with labels or --synthetic N")
    if isinstance(checkpoint_every, bool) or not isinstance(checkpoint_every, int) or checkpoint_every < 1:
        raise InputError(f"checkpoint_every must be a positive number of steps, got {checkpoint_every!r}")
    if all_around is None:
        all_around = [s.name.startswith("synthetic/") for s in real]
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    aug = aug or Augment()
    net = RangeUNet(widths=widths).to(device)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    cw_list = None if class_weight is None else [float(v) for v in np.asarray(class_weight, dtype=np.float32)]
    ident = {"steps": steps, "batch": batch, "lr": lr, "seed": seed, "real_fraction": real_fraction,
             "minutes": minutes, "widths": list(widths), "cols": cols, "crop_cols": crop_cols,
             "aug": dataclasses.asdict(aug), "range_ref": range_ref, "class_weight": cw_list,
             **(identity or {}), "data": data_fingerprint(real, synth, all_around)}
    step, history, elapsed = 0, [], 0.0
    if resume is not None:
        step, history, elapsed = restore(resume, identity=ident, net=net, opt=opt, rng=rng, device=device)
    start = step
    pools = ([(s, bool(a)) for s, a in zip(real, all_around, strict=True)],
             [(s, s.name.startswith("synthetic/")) for s in synth])
    p_real = real_fraction if (real and synth) else (1.0 if real else 0.0)
    t0 = time.monotonic() - elapsed
    budget = None if minutes is None else minutes * 60.0
    bar = tqdm(total=steps, initial=step, desc="training", disable=not progress, dynamic_ncols=True)
    cw = None if cw_list is None else torch.tensor(cw_list, dtype=torch.float32, device=device)
    net.train()
    while step < steps:
        elapsed = time.monotonic() - t0
        prog = step / steps
        if budget is not None:
            if elapsed >= budget:
                break
            prog = max(prog, elapsed / budget)
        for g in opt.param_groups:
            g["lr"] = lr * lr_at(prog)
        items = []
        for _ in range(batch):
            pool = pools[0] if rng.random() < p_real else pools[1]
            items.append(pool[int(rng.integers(len(pool)))])
        # frames labelled all around (synthetic ones) are cropped at a random azimuth
        b = training_batch([s for s, _ in items], rng, aug, cols=cols, crop_cols=crop_cols,
                           random_crop=[a for _, a in items], range_ref=range_ref)
        if b["targets"].numel() == 0:
            continue
        b = {k: v.to(device) for k, v in b.items()}
        logits = net(b["img"], b["batch"], b["pixel"], b["point_feat"], b["behind"])
        ce = torch.nn.functional.cross_entropy(logits, b["targets"], reduction="none")
        w = b["weights"] if cw is None else b["weights"] * cw[b["targets"]]
        loss = (ce * w).sum() / b["targets"].numel()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 5.0)
        opt.step()
        history.append(float(loss.detach()))
        step += 1
        bar.update(1)
        if step % 10 == 0:
            bar.set_postfix(loss=f"{np.mean(history[-50:]):.4f}", lr=f"{opt.param_groups[0]['lr']:.1e}")
        if log is not None and step % 100 == 0:
            log(f"step {step} loss {np.mean(history[-100:]):.4f}")
        if on_step is not None:
            on_step(step, steps, history[-1])
        if checkpoint is not None and step % checkpoint_every == 0:
            checkpoint(pack(net=net, opt=opt, rng=rng, step=step, history=history, identity=ident,
                            elapsed=time.monotonic() - t0, device=device), step)
    bar.close()
    net.eval()
    record = {"steps": step, "seconds": round(time.monotonic() - t0, 1), "resumed_from": start,
              "loss_first50": float(np.mean(history[:50])) if history else None,
              "loss_last50": float(np.mean(history[-50:])) if history else None,
              "history": history}
    return net, record


@dataclass
class TrainedModel:
    """A trained network (CPU, eval mode) and its model file's bytes, named by their hash."""

    net: RangeUNet
    record: dict  # steps, seconds (wall time, not in the file), losses, loss_first50, loss_last50
    model_bytes: bytes
    spec: TrainSpec

    @property
    def version(self) -> str:
        return file_version(self.model_bytes)

    def save(self, path) -> None:
        write_atomic(path, self.model_bytes)


def frame_samples(frames, loss: str, params: dict) -> tuple[list[Sample], list[bool]]:
    """Samples of labelled sane.scene.Frame objects and whether each is labelled all around: a
    frame with camera 2's calibration has targets only inside that camera's view, one without is
    labelled everywhere (and cropped at any azimuth, as synthetic frames are)."""
    out, around = [], []
    for f in frames:
        if f.points.shape[0] == 0:
            continue
        out.append(make_sample(f, loss, params, use_calib=f.calib is not None))
        around.append(f.calib is None)
    return out, around


def train_model(frames, spec: TrainSpec | dict | None = None, *, checkpoint=None, checkpoint_every: int = 100,
                resume: bytes | None = None, progress=None) -> TrainedModel:
    """Train a segmenter on labelled frames plus ``spec.synthetic`` synthetic ones (see ``train``
    for ``checkpoint``, ``resume`` and ``progress(step, steps, loss)``). The model file holds no
    wall-clock value: the same spec and data give the same bytes, hence the same version."""
    spec = spec if isinstance(spec, TrainSpec) else TrainSpec.from_dict(spec)
    device = resolve_device(spec.device)
    real, around = frame_samples(frames, spec.loss, spec.params)
    synth = synthetic_samples(spec.synthetic, spec.seed, spec.loss, spec.params, progress=False)
    cw = class_weights(real + synth, spec.class_balance)
    net, record = train(real, synth, steps=spec.steps, batch=spec.batch, lr=spec.lr, seed=spec.seed,
                        real_fraction=spec.real_fraction, widths=spec.widths, class_weight=cw,
                        all_around=around, device=device, progress=False, checkpoint=checkpoint,
                        checkpoint_every=checkpoint_every, resume=resume, on_step=progress,
                        identity={"spec": spec.to_dict()})
    net = net.cpu()
    meta = {"id": weights_id(net), "spec": spec.to_dict(), "device": device,
            "data": data_fingerprint(real, synth, around), "frames": len(real), "synthetic_frames": len(synth),
            "class_weights": [round(float(v), 4) for v in cw], "steps": record["steps"],
            "loss_first50": record["loss_first50"], "loss_last50": record["loss_last50"],
            "torch": str(torch.__version__)}
    blob = model_bytes(net, cols=DEFAULT_COLS, loss=spec.loss, params=spec.params if spec.loss == "denoise" else {},
                       meta=meta, fg_threshold=spec.fg_threshold, class_threshold=spec.class_threshold)
    record = {k: v for k, v in record.items() if k != "history"} | {"losses": record["history"]}
    return TrainedModel(net, record, blob, spec)


def weights_id(net: RangeUNet) -> str:
    """12 hex digits naming the weights (the segmenter's version string uses it)."""
    digest = hashlib.sha256()
    for v in net.state_dict().values():
        digest.update(v.detach().cpu().numpy().tobytes())
    return digest.hexdigest()[:12]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sane.segmentation.train", description=__doc__.split("\n")[0])
    p.add_argument("--data", action="append", default=[], metavar="DIR", help="labelled data folder (repeatable)")
    p.add_argument("--synthetic", type=int, default=0, metavar="N", help="add N synthetic frames")
    p.add_argument("--loss", choices=("ce", "denoise"), required=True)
    p.add_argument("--out", required=True, metavar="FILE", help="model file to write")
    p.add_argument("--steps", type=int, default=None, help="optimisation steps (default 2000)")
    p.add_argument("--epochs", type=float, default=None, help="passes over the frames (instead of --steps)")
    p.add_argument("--minutes", type=float, default=None, help="stop after this many minutes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--real-fraction", type=float, default=0.5,
                   help="share of batch items drawn from the real frames when both kinds are given")
    for k, v in DEFAULT_PARAMS.items():
        p.add_argument(f"--{k}", type=float, default=v, help=f"Algorithm 1 {k} (default {v})")
    p.add_argument("--range-ref", type=float, default=RANGE_REF,
                   help="weight each point's loss by (range / this)^2, capped at 16 "
                        f"(default {RANGE_REF:g}: no range weighting)")
    p.add_argument("--class-balance", type=float, default=0.5, metavar="POWER",
                   help="weight a rarer object class's points by (commonest class's points / its points) "
                        "** POWER, capped at 20 (default 0.5; 0 turns it off)")
    p.add_argument("--fg-threshold", type=float, default=None,
                   help="stored in the model: foreground when P(background) is below this "
                        "(default: argmax)")
    p.add_argument("--class-threshold", type=float, default=None,
                   help="stored in the model: a foreground point's class is reported only when its "
                        "probability given foreground reaches this (default: always)")
    p.add_argument("--sidecar", action="store_true",
                   help="also write FILE's header (command, data, thresholds; no weights) as FILE.json")
    p.add_argument("--checkpoint", default=None, metavar="FILE",
                   help="write the training state here every --checkpoint-every steps; resume from it when it exists")
    p.add_argument("--checkpoint-every", type=int, default=100, metavar="N")
    p.add_argument("--device", choices=DEVICES, default="cpu", help="cpu (default), cuda, or auto")
    p.add_argument("--threads", type=int, default=None, help="torch threads (default: OMP_NUM_THREADS)")
    p.add_argument("--no-progress", action="store_true")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    params = {k: getattr(args, k) for k in DEFAULT_PARAMS}
    try:
        real = real_samples(args.data, args.loss, params)
        synth = synthetic_samples(args.synthetic, args.seed, args.loss, params, not args.no_progress)
        n_items = len(real) + len(synth)
        if args.steps is not None:
            steps = args.steps
        elif args.epochs is not None:
            steps = max(1, int(round(args.epochs * n_items / args.batch)))
        else:
            steps = 2000
        print(f"training on {len(real)} real and {len(synth)} synthetic frames, {steps} steps "
              f"of {args.batch}, loss {args.loss}", file=sys.stderr)
        cw = class_weights(real + synth, args.class_balance)
        print(f"class weights {np.round(cw, 2).tolist()}", file=sys.stderr)
        resume = None
        if args.checkpoint and os.path.isfile(args.checkpoint):
            with open(args.checkpoint, "rb") as fh:
                resume = fh.read()
            print(f"resuming from {args.checkpoint}", file=sys.stderr)
        net, record = train(real, synth, steps=steps, class_weight=cw, batch=args.batch, lr=args.lr, seed=args.seed,
                            real_fraction=args.real_fraction, minutes=args.minutes,
                            range_ref=args.range_ref,
                            progress=not args.no_progress,
                            log=(lambda msg: print(msg, file=sys.stderr, flush=True)) if args.no_progress else None,
                            device=resolve_device(args.device), resume=resume,
                            checkpoint=(lambda blob, _step: write_atomic(args.checkpoint, blob))
                            if args.checkpoint else None, checkpoint_every=args.checkpoint_every,
                            identity={"loss": args.loss, "params": params, "class_balance": args.class_balance})
    except SaneError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    meta = {
        "id": weights_id(net),
        "command": "python -m sane.segmentation.train " + shlex.join(argv),
        "data": [os.path.abspath(d) for d in args.data],
        "real_frames": len(real),
        "synthetic_frames": len(synth),
        "seed": args.seed, "lr": args.lr, "batch": args.batch, "real_fraction": args.real_fraction,
        "range_ref": args.range_ref,
        "class_balance": args.class_balance, "class_weights": [round(float(v), 4) for v in cw],
        "steps": record["steps"], "seconds": record["seconds"],
        "loss_first50": record["loss_first50"], "loss_last50": record["loss_last50"],
        "torch": str(torch.__version__), "threads": torch.get_num_threads(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    save_model(args.out, net, cols=DEFAULT_COLS, loss=args.loss, params=params if args.loss == "denoise" else {},
               meta=meta, fg_threshold=args.fg_threshold, class_threshold=args.class_threshold)
    if args.sidecar:
        _, header = load_model(args.out)
        with open(os.path.splitext(args.out)[0] + ".json", "w", encoding="utf-8") as fh:
            json.dump(header, fh, indent=1, sort_keys=True)
            fh.write("\n")
    print(f"wrote {args.out}: {record['steps']} steps in {record['seconds']} s, "
          f"loss {record['loss_first50']:.4f} -> {record['loss_last50']:.4f}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
