"""The training loop shared by the encoder, the BC policy and the density.

Every run folder gets ``config.json`` + ``model.safetensors`` (the best model on the
validation metric), ``metrics.json`` (loss curves), and ``last.safetensors`` +
``state.json`` (weights and Adam state of the last evaluation) for ``--resume``.
Batches are drawn from ``numpy.random.default_rng([seed, step])``, so a resumed run draws
the same batches as an uninterrupted one.
"""

from __future__ import annotations

import json
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from safetensors.torch import load_file
from torch.nn import functional as F
from tqdm import tqdm

from b2m.config import to_json_dict
from b2m.data import Dataset, open_dataset
from b2m.data.arrays import FlatEpisodes
from b2m.models.checkpoint import RunError, read_run_config, save_model, save_tensors, write_json


@dataclass
class Loop:
    """What a trainer hands to :func:`fit`."""

    kind: str
    model: torch.nn.Module
    train_cfg: dict[str, Any]
    batch: Callable[[np.random.Generator], Any]
    loss: Callable[[Any], tuple[torch.Tensor, dict[str, float]]]
    evaluate: Callable[[], tuple[float, dict[str, float]]]
    extra_config: Callable[[], dict[str, Any]] | None = None


@dataclass
class Split:
    """A dataset's train and valid episodes, flattened, with what the trainers need to know of it."""

    train: FlatEpisodes
    valid: FlatEpisodes
    image_size: int
    task: str


def start_run(cfg: Any, check: Callable[[Dataset], None] | None = None) -> Split:
    """Threads, seeds and the run folder of ``cfg.out``, then the train/valid split of ``cfg.data``.

    ``check`` sees the opened dataset first and raises if the trainer cannot use it.
    """
    set_threads()
    seed_everything(cfg.seed)
    with open_dataset(cfg.data) as ds:
        if check is not None:
            check(ds)
        split = Split(FlatEpisodes.load(ds, ds.train), FlatEpisodes.load(ds, ds.valid), ds.image_shape[0], ds.task)
    # Only once the data is known to be usable: --overwrite deletes the run that was there.
    prepare_run_dir(cfg.out, cfg.resume, cfg.overwrite)
    if cfg.resume:
        check_resume(cfg)
    return split


def require_demos(ds: Dataset, who: str) -> None:
    """Refuse exploration data where task demonstrations are needed (``who``: e.g. "BC imitates")."""
    if ds.kind != "demos":
        raise ValueError(f"{ds.path}: is {ds.kind!r} data, but {who} task demonstrations; pass a file written by "
                         "`b2m collect demos` (or `b2m collect rollouts`)")


def set_threads() -> None:
    torch.set_num_threads(max(1, os.cpu_count() or 1))


# What a resumed run may change: how long it trains and how often it is evaluated.
RESUMABLE_CHANGES = frozenset({"steps", "eval_every", "resume", "overwrite", "out"})
# What a run started before a field existed ran with, where that is not the field's default now.
BEFORE_FIELD = {"select_on": "loss"}


def check_resume(cfg: Any) -> None:
    """Refuse to resume ``cfg.out`` with other data or settings than it was started with.

    Path fields count as changed only when both files exist and differ, so that a run moved
    or resumed from another working directory is not refused for its relative paths.
    """
    cfg_path = Path(cfg.out) / "config.json"
    if not cfg_path.exists():  # no checkpoint was kept yet (no finite valid metric)
        return
    before = json.loads(cfg_path.read_text()).get("train", {})
    # A run started before a field existed ran with that field's default (new fields keep the old behaviour).
    defaults = {f.name: f.default for f in fields(cfg) if isinstance(f.default, (bool, int, float, str))}
    before = {**defaults, **{k: v for k, v in BEFORE_FIELD.items() if k in defaults}, **before}
    now = to_json_dict(cfg)
    changed = []
    for key, value in now.items():
        if key in RESUMABLE_CHANGES or key not in before or before[key] == value:
            continue
        if isinstance(getattr(cfg, key), Path) and before[key] is not None and value is not None:
            old, new = Path(before[key]), Path(value)
            if not (old.exists() and new.exists()) or os.path.samefile(old, new):
                continue
        changed.append(f"{key} ({before[key]!r} -> {value!r})")
    if changed:
        raise ValueError(f"{cfg.out}: was started with other settings; --resume would mix them: {', '.join(changed)}. "
                         "Resume with the run's own settings (its config.json, under 'train'; only --steps and "
                         "--eval-every may change), or start a new run in another --out")


def prepare_run_dir(out: Path, resume: bool, overwrite: bool) -> None:
    out = Path(out)
    if out.is_file():
        raise RunError(f"{out}: is a file; --out names a run folder (a new or empty one, or a run to --resume "
                       "or --overwrite)")
    if resume:
        if not (out / "state.json").exists():
            raise RunError(f"{out}: nothing to resume (no state.json); run without --resume to start it")
        return
    if out.exists() and any(out.iterdir()):
        if not overwrite:
            raise FileExistsError(f"{out} exists and is not empty; pass --resume to continue it or --overwrite to replace it")
        for name in ("model.safetensors", "last.safetensors", "state.json", "metrics.json", "config.json"):
            (out / name).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)


def _flatten_optimizer(opt: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    flat = {}
    for i, st in opt.state_dict()["state"].items():
        for k, v in st.items():
            flat[f"opt.{i}.{k}"] = torch.as_tensor(v)
    return flat


def _restore_optimizer(opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor]) -> None:
    state: dict[int, dict[str, torch.Tensor]] = {}
    for key, v in tensors.items():
        if key.startswith("opt."):
            _, i, k = key.split(".", 2)
            state.setdefault(int(i), {})[k] = v
    opt.load_state_dict({"state": state, "param_groups": opt.state_dict()["param_groups"]})


def shift_offsets(pad: int, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """n random crop offsets (dx, dy), each in [0, 2 * pad], for ``random_shift``."""
    return rng.integers(0, 2 * pad + 1, n), rng.integers(0, 2 * pad + 1, n)


def random_shift(x: torch.Tensor, pad: int, rng: np.random.Generator,
                 offsets: tuple[np.ndarray, np.ndarray] | None = None) -> torch.Tensor:
    """DrQ-style augmentation: pad by replication, crop back at a random offset per image.

    ``offsets`` (dx, dy), each (B,) in [0, 2 * pad], replaces the random ones: the encoder shifts
    both frames of a transition pair alike, so that their latent difference is still the action.
    """
    if pad == 0:
        return x
    B, _, H, W = x.shape
    xp = F.pad(x, (pad,) * 4, mode="replicate")
    dx, dy = offsets if offsets is not None else shift_offsets(pad, B, rng)
    return torch.stack([xp[b, :, dy[b]:dy[b] + H, dx[b]:dx[b] + W] for b in range(B)]).contiguous(
        memory_format=torch.channels_last)


CPUINFO = Path("/proc/cpuinfo")


def resolve_precision(precision: str) -> str:
    """'auto' -> 'bf16' on CPUs with AMX (Linux /proc/cpuinfo flag amx_bf16), else 'fp32'."""
    if precision != "auto":
        return precision
    try:
        flags = CPUINFO.read_text()
    except OSError:
        return "fp32"
    return "bf16" if " amx_bf16" in flags else "fp32"


class WeightAverage:
    """An exponential moving average of a model's weights (Polyak averaging), with a warm-up.

    The decay at update n is ``min(decay, (1 + n) / (10 + n))``, so the first updates do not
    drag the random initial weights along for thousands of steps. Integer buffers are copied.
    """

    def __init__(self, model: torch.nn.Module, decay: float) -> None:
        self.decay, self.updates = decay, 0
        self.shadow = {k: v.detach().clone() for k, v in model.state_dict().items()}

    @torch.no_grad()
    def update(self, model: torch.nn.Module) -> None:
        self.updates += 1
        d = min(self.decay, (1 + self.updates) / (10 + self.updates))
        for k, v in model.state_dict().items():
            if v.is_floating_point():
                self.shadow[k].lerp_(v, 1.0 - d)
            else:
                self.shadow[k].copy_(v)

    @contextmanager
    def applied(self, model: torch.nn.Module):
        """Inside the block the model holds the averaged weights; its own come back after."""
        own = {k: v.detach().clone() for k, v in model.state_dict().items()}
        model.load_state_dict(self.shadow)
        try:
            yield
        finally:
            model.load_state_dict(own)


def fit(loop: Loop, out: Path, steps: int, lr: float, eval_every: int, resume: bool = False,
        desc: str = "train", precision: str = "fp32", ema_decay: float = 0.0, warmup_steps: int = 0) -> dict[str, Any]:
    """Train ``loop.model`` with Adam (cosine-decayed lr) for ``steps`` steps, keeping the best on validation.

    ``warmup_steps`` > 0 ramps the lr up linearly over the first that many steps (see :func:`cosine_lr`).

    ``precision`` 'bf16' computes the training losses under bfloat16 autocast (the models
    keep their heads in fp32, see ``fp32_head``); weights, Adam and validation stay fp32.
    ``ema_decay`` > 0 validates and saves an exponential moving average of the weights
    (:class:`WeightAverage`) instead of the weights themselves; training is unchanged.
    """
    out = Path(out)
    model = loop.model
    bf16 = resolve_precision(precision) == "bf16"
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    ema = WeightAverage(model, ema_decay) if ema_decay > 0 else None
    metrics: dict[str, Any] = {"train": [], "valid": [], "best_step": None, "best_valid": float("inf"),
                               "precision": "bf16" if bf16 else "fp32"}
    start, elapsed0 = 0, 0.0
    if resume:
        state = json.loads((out / "state.json").read_text())
        tensors = load_file(str(out / "last.safetensors"))
        model.load_state_dict({k[len("model."):]: v for k, v in tensors.items() if k.startswith("model.")})
        _restore_optimizer(opt, tensors)
        if ema is not None:
            ema.shadow = {k[len("ema."):]: v for k, v in tensors.items() if k.startswith("ema.")}
            ema.updates = state["step"]
        metrics = json.loads((out / "metrics.json").read_text())
        start, elapsed0 = state["step"], state.get("elapsed_s", 0.0)
        if start >= steps:
            return metrics
    t0 = time.perf_counter()
    running: dict[str, float] = {}

    def validate_and_keep(step: int) -> None:
        model.eval()
        with torch.no_grad():
            val, logs = loop.evaluate()
        model.train()
        metrics["valid"].append({"step": step, "metric": val, **logs})
        if val < metrics["best_valid"]:
            metrics["best_valid"], metrics["best_step"] = val, step
            save_model(out, loop.kind, model, loop.train_cfg, loop.extra_config() if loop.extra_config else None)

    def checkpoint(step: int) -> None:
        if ema is None:
            validate_and_keep(step)
        else:
            with ema.applied(model):
                validate_and_keep(step)
        metrics["train_time_s"] = elapsed0 + time.perf_counter() - t0
        averaged = {} if ema is None else {f"ema.{k}": v for k, v in ema.shadow.items()}
        save_tensors(out / "last.safetensors", {**{f"model.{k}": v for k, v in model.state_dict().items()},
                                               **averaged, **_flatten_optimizer(opt)})
        write_json(out / "metrics.json", metrics)
        write_json(out / "state.json", {"step": step, "elapsed_s": metrics["train_time_s"]})

    model.train()
    with tqdm(total=steps, initial=start, desc=desc, unit="step", dynamic_ncols=True) as bar:
        for step in range(start + 1, steps + 1):
            seed = loop.train_cfg.get("seed", 0)
            batch = loop.batch(np.random.default_rng([seed, step]))
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                loss, logs = loop.loss(batch)
            for group in opt.param_groups:
                group["lr"] = cosine_lr(lr, step, steps, warmup=warmup_steps)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if ema is not None:
                ema.update(model)
            for k, v in {"loss": loss.item(), **logs}.items():
                running[k] = 0.9 * running.get(k, v) + 0.1 * v
            if step % 25 == 0 or step == steps:
                metrics["train"].append({"step": step, **{k: round(v, 6) for k, v in running.items()}})
                bar.set_postfix(loss=f"{running['loss']:.4g}", best=f"{metrics['best_valid']:.4g}")
            bar.update(1)
            if step % eval_every == 0 or step == steps:
                checkpoint(step)
    # The model in memory is the last one; callers that need the best reload it from disk.
    return metrics


def write_calibration(out: Path, kind: str, calib: dict[str, Any]) -> None:
    """Store values calibrated after training in the run's config.json, under ``calibration``."""
    run_cfg = read_run_config(out, kind)
    run_cfg["calibration"] = calib
    write_json(Path(out) / "config.json", run_cfg)


def run_data_path(run: Path, trained: dict[str, Any], data: Path | None) -> Path:
    """``data``, or the dataset that a run's stored training config (``trained``) names; it must exist."""
    data = Path(data) if data is not None else Path(trained.get("data", ""))
    if not data.is_file():
        raise RunError(f"{run}: the demonstrations it was trained on ({data}) are not there; "
                       "pass --data with that dataset")
    return data


def check_run_data(run: Path, trained: dict[str, Any], ds: Dataset, data: Path) -> None:
    """Refuse a dataset of another task or image size than the one the run was trained on."""
    for key, have in (("task", ds.task), ("image_size", ds.image_shape[0])):
        if trained.get(key) not in (None, have):
            raise ValueError(f"{data}: holds {key} {have!r}, but {run} was trained on {key} {trained[key]!r}; "
                             "pass --data with the dataset it was trained on")


def recalibrate_run(run: Path, kind: str, data: Path | None, updates: dict[str, Any],
                    compute: Callable[[Split], dict[str, Any]]) -> dict[str, Any]:
    """Recompute the ``calibration`` of a trained run on its data's held-out episodes, without retraining.

    Calibration reads the kept checkpoint after training and never feeds back into it, so a
    run retrained with other quantiles has the same weights (measured: byte-identical) and
    the values computed here. ``updates`` (the quantiles) replace those of the run's stored
    training config, so that config.json still says how its calibration was made.
    """
    run_cfg = read_run_config(run, kind)
    trained = run_cfg.get("train", {})
    data = run_data_path(run, trained, data)
    with open_dataset(data) as ds:
        check_run_data(run, trained, ds, data)
        split = Split(FlatEpisodes.load(ds, ds.train), FlatEpisodes.load(ds, ds.valid), ds.image_shape[0], ds.task)
    calib = compute(split)
    run_cfg["train"] = {**trained, **updates}
    run_cfg["calibration"] = calib
    write_json(Path(run) / "config.json", run_cfg)
    return calib


def cosine_lr(lr: float, step: int, steps: int, final_fraction: float = 0.1, warmup: int = 0) -> float:
    """Cosine decay from ``lr`` to ``final_fraction * lr`` over the run (a function of the step, so resumable).

    ``warmup`` > 0 scales it by ``step / warmup`` over the first ``warmup`` steps (steps count from 1).
    """
    c = 0.5 * (1 + np.cos(np.pi * min(step, steps) / steps))
    ramp = min(1.0, step / warmup) if warmup > 0 else 1.0
    return ramp * lr * (final_fraction + (1 - final_fraction) * c)


def seed_everything(seed: int) -> None:
    torch.manual_seed(seed)
    np.random.seed(seed)
