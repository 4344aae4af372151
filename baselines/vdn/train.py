"""Train a VDN (`python -m baselines.vdn.train --config NAME --data ROOT`): Adam, stepped lr, ramped scalar loss, resumable.

Outputs in `--out`: `last.pt` (full training state, written every epoch and every N steps),
`best.pt` (`{config, state_dict, meta}` of the best validation mean of AP^kp and AP^vd),
`log.csv` and `curves.png`. `--resume` continues from `last.pt` and ends exactly where an
uninterrupted run would: batches are keyed by (seed, epoch, position) and the model, optimiser,
scheduler, RNG and running-loss state are all restored. `--init-from CKPT` starts a fresh run (new
optimiser and schedule) from the weights of a suite checkpoint of the same architecture, and records
that checkpoint's provenance in `meta["init_from"]`.

Multi-process: `torchrun --nproc_per_node=N -m baselines.vdn.train …` trains one DistributedDataParallel
replica per process (gloo on CPU, nccl with `--device cuda`); each epoch's permutation is dealt out
to the ranks as `DistributedSampler` would (so the global batch is N × batch size), and only rank 0
validates, logs and writes checkpoints. Without torchrun (WORLD_SIZE unset or 1) nothing changes.
"""

from __future__ import annotations

import argparse
import hashlib
import logging
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader
from tqdm import tqdm

from pointer10k import fileio
from pointer10k.argtypes import int_at_least, positive_float, positive_int
from pointer10k.groundtruth import read_json

from .backbones import load_pretrained
from .checkpoint import checkpoint_config, load_state, make_checkpoint, read_checkpoint, save_checkpoint
from .configs import CONFIGS, VDNConfig, get_config
from .data import EpochSampler, MeterPatches, ShardedEpochSampler, worker_init
from .distributed import Distributed, setup_distributed
from .model import VDN
from .precision import PRECISIONS, autocast, bf16_for
from .runlog import write_log
from .validation import validate

log = logging.getLogger(__name__)


@dataclass
class TrainOptions:
    """How to run (not what to train): paths, seed, workers, precision, checkpoint cadence."""

    data: Path
    out: Path
    seed: int = 0
    workers: int = 1
    precision: str = "auto"  # auto | fp32 | bf16
    checkpoint_every: int = 100  # steps
    resume: bool = False
    force: bool = False
    pretrained: Path | None = None
    init_from: Path | None = None  # a suite VDN checkpoint whose weights start the run (fine-tuning)
    progress: bool = True
    stop_after_steps: int | None = None  # end (as a kill would, after a checkpoint) once this many steps are done
    device: str = "cpu"  # cpu | cuda (under torchrun: cuda:LOCAL_RANK)
    extra_meta: dict[str, Any] = field(default_factory=dict)


def lr_factor(config: VDNConfig, epoch: int) -> float:
    """×`lr_factor` at each milestone (fractions of the epochs): the paper's 140/190 of 200.

    A milestone is the 0-based epoch round(m × epochs) (Python's round, half to even), so with 10 or
    fewer epochs the 95 % milestone falls at `epochs` itself and only the first drop happens.
    """
    passed = sum(epoch >= round(m * config.epochs) for m in config.lr_milestones)
    return config.lr_factor ** passed


def scalar_weight(config: VDNConfig, epoch: int) -> float:
    """μ·ε/E with ε the 0-based epoch: zero in the first epoch, rising towards μ; μ throughout without the ramp.

    The paper's ramp lets the heatmap settle before the scalar map pulls on the shared features; a
    fine-tune from trained weights has no such need, and restarting the ramp would starve the scalar head.
    """
    return config.mu * epoch / config.epochs if config.mu_ramp else config.mu


def vdn_loss(heatmap: torch.Tensor, scalar: torch.Tensor, target_heatmap: torch.Tensor, target_scalar: torch.Tensor,
             weight: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(total, heatmap MSE, scalar-map MSE) in fp32 whatever precision the outputs came in."""
    lh = F.mse_loss(heatmap.float(), target_heatmap)
    lv = F.mse_loss(scalar.float(), target_scalar)
    return lh + weight * lv, lh, lv


def train_step(model: VDN, optimizer: torch.optim.Optimizer, batch: dict[str, torch.Tensor], weight: float,
               bf16: bool, network: torch.nn.Module | None = None) -> tuple[float, float, float]:
    """One optimisation step on `batch`; returns the (total, heatmap, scalar) losses.

    `network` is the module to call when it is not `model` itself (its DistributedDataParallel wrapper).
    """
    device = model.mean.device
    if device.type != "cpu":
        batch = {k: v.to(device, non_blocking=True) for k, v in batch.items() if k in ("image", "heatmap", "scalar")}
    x = model.preprocess(batch["image"])
    with autocast(bf16, device.type):
        heatmap, scalar = (model if network is None else network)(x)
    loss, lh, lv = vdn_loss(heatmap, scalar, batch["heatmap"], batch["scalar"], weight)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return loss.item(), lh.item(), lv.item()


def data_hash(root: Path) -> str:
    """The dataset's content hash from meta.json, else the SHA-256 of the train annotation file."""
    meta = root / "meta.json"
    if meta.is_file():
        value = read_json(meta)
        if isinstance(value, dict) and value.get("content_hash"):
            return str(value["content_hash"])
    ann = root / "annotations" / "ann_train_pointer.json"
    return "sha256:" + hashlib.sha256(ann.read_bytes()).hexdigest()


def code_version() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                             text=True, timeout=5)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def train(config: VDNConfig, options: TrainOptions) -> Path:
    """Train (or resume) `config` on `options.data`; returns the output folder.

    Under torchrun (WORLD_SIZE > 1) each process trains one DDP replica on its shard of every epoch.
    """
    ctx, joined = setup_distributed(options.device)
    try:
        return _train(config, options, ctx)
    finally:
        if joined:
            dist.destroy_process_group()


ARCHITECTURE_FIELDS = ("backbone", "input_size", "deconv_filters", "num_deconv")
RUN_FILES = ("last.pt", "best.pt", "log.csv", "curves.png")  # what a run writes into its folder


def init_weights(model: VDN, config: VDNConfig, path: Path) -> dict[str, Any]:
    """Start from the weights of a suite checkpoint of the same architecture; returns its provenance for `meta`.

    Only the weights are taken: the optimiser, schedule and epoch count start afresh (fine-tuning).
    """
    ckpt = read_checkpoint(path)
    stored = checkpoint_config(path, ckpt)
    differ = [f for f in ARCHITECTURE_FIELDS if getattr(stored, f) != getattr(config, f)]
    if differ:
        raise ValueError(f"{path}: --init-from checkpoint ({stored.name}) does not fit config {config.name}: "
                         f"{', '.join(differ)} differ")
    load_state(model, ckpt["state_dict"], f"{path} (config {stored.name})", stored.name)
    meta = ckpt["meta"]
    return {"path": str(path), "config": stored.name, "data_hash": meta.get("data_hash"),
            "epochs": meta.get("epochs"), "init_from": meta.get("init_from")}


def restore_run(last: Path, config: VDNConfig, seed: int, world_size: int, bf16: bool, model: VDN,
                optimizer: torch.optim.Optimizer, scheduler) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Load a run's `last.pt` into the model, optimiser, scheduler and torch RNG, after checking it fits this run.

    Returns the loop's progress (epoch, step, history, best, sums, data_hash) and the provenance of the
    weights the run started from (`meta["init_from"]`). A checkpoint of another config, seed, process
    count or precision, or one without a training state (a best.pt), is refused naming the file.
    """
    ckpt = read_checkpoint(last)
    stored = checkpoint_config(last, ckpt)
    if stored != config:
        raise ValueError(f"{last}: checkpoint was trained with config {stored} which differs from {config}")
    if not isinstance(ckpt.get("train"), dict):
        raise ValueError(f"{last}: not a run's last.pt (no training state; best.pt cannot be resumed)")
    load_state(model, ckpt["state_dict"], str(last), config.name)
    state = ckpt["train"]
    try:
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        torch.set_rng_state(state["torch_rng"])
        progress = {"epoch": state["epoch"], "step": state["step"], "history": list(state["history"]),
                    "best": state["best"], "sums": list(state["sums"]), "data_hash": state.get("data_hash")}
        run_seed = state["seed"]
    except (KeyError, TypeError, ValueError, RuntimeError) as e:
        raise ValueError(f"{last}: malformed training state ({type(e).__name__}: {e})") from None
    if run_seed != seed:
        raise ValueError(f"{last}: run used seed {run_seed}, not {seed}")
    if state.get("world_size", 1) != world_size:
        raise ValueError(f"{last}: run used {state.get('world_size', 1)} processes, not {world_size}")
    precision = "bf16" if bf16 else "fp32"
    if state.get("precision", precision) != precision:
        raise ValueError(f"{last}: run trained in {state['precision']}, this one would in {precision} "
                         "(pass the run's --precision; auto resolves per machine)")
    return progress, ckpt["meta"].get("init_from")


def _train(config: VDNConfig, options: TrainOptions, ctx: Distributed) -> Path:
    out = Path(options.out)
    last = out / "last.pt"
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: is a file; --out must be a run folder")
    fileio.check_output_path(out, force=True, inputs=[options.data])  # not below a file, not the data
    if options.force and not options.resume:
        for source in (options.init_from, options.pretrained):
            if source is not None and Path(source).resolve().parent == out.resolve() and Path(source).name in RUN_FILES:
                raise ValueError(f"{source}: --force would delete it with the old run in {out}; copy it elsewhere first")
    if options.resume:
        if not last.is_file():
            raise ValueError(f"{last}: nothing to resume (no last.pt in {out})")
    elif out.exists() and any(out.iterdir()) and not options.force:
        raise ValueError(f"{out} already holds a run: pass --resume to continue it or --force to overwrite it")
    bf16 = bf16_for(ctx.device, options.precision)

    torch.manual_seed(options.seed)
    model = VDN.from_config(config).to(memory_format=torch.channels_last)
    if options.pretrained:
        load_pretrained(model.backbone, options.pretrained)
    init_meta = None if options.resume or options.init_from is None else init_weights(model, config, options.init_from)
    if ctx.device.type != "cpu":
        model = model.to(ctx.device)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda e: lr_factor(config, e))
    epoch, step, history, best = 0, 0, [], -1.0
    sums = [0.0, 0.0, 0.0, 0]
    resumed_data_hash = None

    if options.resume:
        progress, init_meta = restore_run(last, config, options.seed, ctx.world_size, bf16, model, optimizer, scheduler)
        epoch, step, history, best, sums = (progress[k] for k in ("epoch", "step", "history", "best", "sums"))
        resumed_data_hash = progress["data_hash"]
        if ctx.main:
            log.info("resumed %s at epoch %d, step %d", out, epoch, step)
    # DDP broadcasts rank 0's weights at construction and all-reduces (averages) gradients in backward.
    network = None if ctx.world_size == 1 else DistributedDataParallel(
        model, device_ids=[ctx.device.index] if ctx.device.type == "cuda" else None)

    train_set = MeterPatches.from_split(options.data, "train_pointer", config.input_size, config.heatmap_size,
                                        sigma=config.sigma, augment=True, seed=options.seed)
    val_set = MeterPatches.from_split(options.data, "val_pointer", config.input_size, config.heatmap_size,
                                      sigma=config.sigma)
    steps_per_epoch = len(train_set) // ctx.world_size // config.batch_size
    if steps_per_epoch == 0:
        raise ValueError(f"{options.data}: {len(train_set)} training meters, fewer than one batch of "
                         f"{config.batch_size}" + (f" per process for {ctx.world_size}" if ctx.world_size > 1 else ""))
    meta = {"data": str(options.data), "data_hash": data_hash(Path(options.data)), "code_version": code_version(),
            "seed": options.seed, "precision": "bf16" if bf16 else "fp32", **options.extra_meta}
    if resumed_data_hash is not None and resumed_data_hash != meta["data_hash"]:
        raise ValueError(f"{last}: run trained on data with hash {resumed_data_hash[:12]}…, {options.data} hashes to "
                         f"{meta['data_hash'][:12]}…: resume it on the same dataset")
    if init_meta is not None:
        meta["init_from"] = init_meta
    if ctx.world_size > 1:
        meta["world_size"] = ctx.world_size
    log.info("%s: %d train meters, %d val meters, %d steps/epoch, %d epochs, %s", config.name, len(train_set),
             len(val_set), steps_per_epoch, config.epochs, meta["precision"])
    # Only now, with every input checked and loaded, may the old run go.
    ctx.barrier()  # every rank has checked the folder before rank 0 writes into it
    if ctx.main:
        out.mkdir(parents=True, exist_ok=True)
        if options.force and not options.resume:  # nothing of the old run may outlive it (an old best.pt above all)
            for name in RUN_FILES:
                (out / name).unlink(missing_ok=True)

    def save_last() -> None:
        if not ctx.main:
            return
        train_state = {"optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(), "epoch": epoch,
                       "step": step, "history": history, "best": best, "sums": sums, "seed": options.seed,
                       "torch_rng": torch.get_rng_state(), "precision": meta["precision"],
                       "data_hash": meta["data_hash"]}
        if ctx.world_size > 1:
            train_state["world_size"] = ctx.world_size
        save_checkpoint(make_checkpoint(config, model, {**meta, "epochs_done": epoch}, train=train_state), last)

    model.train()
    steps_done = 0
    while epoch < config.epochs:
        weight = scalar_weight(config, epoch)
        started = time.perf_counter()
        if ctx.world_size == 1:
            sampler = EpochSampler(len(train_set), options.seed, epoch, start=step * config.batch_size)
        else:
            sampler = ShardedEpochSampler(len(train_set), options.seed, epoch, ctx.rank, ctx.world_size,
                                          start=step * config.batch_size)
        loader = DataLoader(train_set, batch_size=config.batch_size, sampler=sampler, drop_last=True,
                            num_workers=options.workers, worker_init_fn=worker_init)
        bar = tqdm(loader, total=steps_per_epoch, initial=step, desc=f"epoch {epoch + 1}/{config.epochs}",
                   disable=not options.progress or not ctx.main, leave=False)
        for batch in bar:
            total, lh, lv = ctx.mean(train_step(model, optimizer, batch, weight, bf16, network))
            sums = [sums[0] + total, sums[1] + lh, sums[2] + lv, sums[3] + 1]
            step += 1
            steps_done += 1
            bar.set_postfix(loss=f"{sums[0] / sums[3]:.3g}")
            if step < steps_per_epoch and options.checkpoint_every and step % options.checkpoint_every == 0:
                save_last()
            if options.stop_after_steps is not None and steps_done >= options.stop_after_steps:
                save_last()
                return out
        bar.close()
        row = {"epoch": epoch + 1, "lr": optimizer.param_groups[0]["lr"], "loss": sums[0] / sums[3],
               "loss_heatmap": sums[1] / sums[3], "loss_scalar": sums[2] / sums[3], "scalar_weight": weight,
               "seconds": time.perf_counter() - started}
        epoch, step, sums = epoch + 1, 0, [0.0, 0.0, 0.0, 0]
        scheduler.step()
        if (epoch % config.val_every == 0 or epoch == config.epochs) and ctx.main:
            metrics = validate(model, val_set, config, config.batch_size, bf16, options.workers, options.progress)
            if metrics is not None:
                row.update(metrics)
                log.info("epoch %d: loss %.4g, AP^kp %.3f, AP^vd %.3f", epoch, row["loss"], metrics["ap_kp"],
                         metrics["ap_vd"])
                if metrics["ap_mean"] > best:
                    best = metrics["ap_mean"]
                    save_checkpoint(make_checkpoint(config, model, {**meta, "epochs": epoch, "val": metrics}),
                                    out / "best.pt")
        history.append(row)
        save_last()
        if ctx.main:
            write_log(history, out)
            log.info("epoch %d done in %.0f s, loss %.4g", epoch, row["seconds"], row["loss"])
        ctx.barrier()  # the other ranks wait for rank 0's validation and checkpoint
    if best < 0 and ctx.main:  # no validation metric was available: the final model is the one to keep
        save_checkpoint(make_checkpoint(config, model, {**meta, "epochs": epoch, "val": None}), out / "best.pt")
    return out


def error_text(e: BaseException) -> str:
    """The message of `e`; for an error a DataLoader worker re-raised, the original's message, not its traceback."""
    text = str(e)
    if "Original Traceback" in text:
        last = text.strip().splitlines()[-1]
        return last.split(": ", 1)[1] if ": " in last else last
    return text


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m baselines.vdn.train", description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True, choices=sorted(CONFIGS), help="named configuration")
    parser.add_argument("--data", required=True, type=Path, help="dataset root in the DESIGN §2 layout")
    parser.add_argument("--out", type=Path, help="output folder (default runs/CONFIG)")
    parser.add_argument("--epochs", type=positive_int, help="override the config's epochs")
    parser.add_argument("--batch-size", type=positive_int, help="override the config's batch size")
    parser.add_argument("--lr", type=positive_float, help="override the config's initial learning rate (e.g. to fine-tune)")
    parser.add_argument("--val-every", type=positive_int, help="validate every K epochs")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int_at_least(0), default=1, help="data-loading processes")
    parser.add_argument("--threads", type=positive_int, help="torch intra-op threads (default: torch's choice)")
    parser.add_argument("--precision", default="auto", choices=PRECISIONS,
                        help="bf16 autocast (auto: where the CPU has native bf16)")
    parser.add_argument("--device", default="cpu", choices=["cpu", "cuda"],
                        help="train on the CPU or a GPU (under torchrun: GPU LOCAL_RANK, nccl)")
    parser.add_argument("--checkpoint-every", type=int_at_least(0), default=100, help="also save last.pt every N steps")
    parser.add_argument("--pretrained", type=Path, help="ImageNet backbone state dict (torchvision names)")
    parser.add_argument("--init-from", type=Path,
                        help="start from the weights of this VDN checkpoint (same architecture), e.g. to fine-tune")
    parser.add_argument("--no-scalar-ramp", action="store_true",
                        help="full scalar-map loss weight μ from the first epoch (for fine-tuning)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from last.pt")
    parser.add_argument("--force", action="store_true", help="overwrite an existing run in --out")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    return parser


def run_config(args: argparse.Namespace) -> VDNConfig:
    """The named configuration with the command line's overrides."""
    return get_config(args.config).with_overrides(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                                                  val_every=args.val_every,
                                                  mu_ramp=False if args.no_scalar_ramp else None)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    main_rank = int(os.environ.get("RANK", "0")) == 0  # under torchrun, only rank 0 logs progress
    logging.basicConfig(level=logging.INFO if main_rank else logging.WARNING,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        config = run_config(args)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    options = TrainOptions(data=args.data, out=args.out or Path("runs") / config.name, seed=args.seed,
                           workers=args.workers, precision=args.precision, checkpoint_every=args.checkpoint_every,
                           resume=args.resume, force=args.force, pretrained=args.pretrained, init_from=args.init_from,
                           progress=not args.no_progress, device=args.device)
    try:
        out = train(config, options)
    except ValueError as e:
        print(f"error: {error_text(e)}", file=sys.stderr)
        return 2
    if main_rank:
        print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

