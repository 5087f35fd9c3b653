"""``b2m train policy``: behaviour cloning on demonstrations (optionally with shifted actions)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from b2m.config import GRIPPER_QUANTILES, CalibratePolicyConfig, TrainPolicyConfig, to_json_dict
from b2m.data.arrays import FlatEpisodes
from b2m.models.checkpoint import load_model
from b2m.models.policy import BCPolicy, PolicyConfig, bc_loss, read_torchvision_weights
from b2m.train.common import (Loop, Split, fit, random_shift, recalibrate_run, require_demos, set_threads, start_run,
                              write_calibration)


def shifted_pairs(eps: FlatEpisodes, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(image index, action index) pairs: image t with the action k steps later, same episode."""
    img, act = [], []
    for s, n in zip(eps.starts, eps.lengths):
        t = np.arange(s, s + n - k)
        img.append(t)
        act.append(t + k)
    return np.concatenate(img), np.concatenate(act)


def run(cfg: TrainPolicyConfig) -> dict[str, Any]:
    # checked before the run folder is made, so that a bad file leaves nothing behind
    pretrained = None if cfg.pretrained is None else read_torchvision_weights(cfg.pretrained)
    split = start_run(cfg, lambda ds: require_demos(ds, "BC imitates"))
    train, valid, size, task = split.train, split.valid, split.image_size, split.task
    ti, ta = shifted_pairs(train, cfg.shift_actions)
    vi, va = shifted_pairs(valid, cfg.shift_actions)
    model = BCPolicy(PolicyConfig(image_size=size, backbone=cfg.backbone, use_gripper=cfg.use_gripper,
                                  action_modes=cfg.action_modes))
    if pretrained is not None:
        model.backbone.load_state_dict(pretrained)
    sample = train.to_float(np.linspace(0, len(train.images) - 1, min(512, len(train.images))).astype(int))
    model.set_normalizer(train.actions[ta, :3], sample, imagenet=cfg.pretrained is not None)
    model = model.to(memory_format=torch.channels_last)

    def batch(rng: np.random.Generator):
        k = rng.integers(0, len(ti), cfg.batch_size)
        x = random_shift(train.to_float(ti[k]), cfg.augment_shift, rng)
        return x, train.gripper[ti[k]], train.actions[ta[k]]

    def loss(b):
        x, g, a = b
        return bc_loss(model, model(x, g), a, cfg.xyz_weight, cfg.gripper_weight, cfg.gripper_loss)

    def evaluate():
        logs: dict[str, float] = {}
        total = 0.0
        for s in range(0, len(vi), 512):
            i, j = vi[s:s + 512], va[s:s + 512]
            l, lg = bc_loss(model, model(valid.to_float(i), valid.gripper[i]), valid.actions[j],
                            cfg.xyz_weight, cfg.gripper_weight, cfg.gripper_loss)
            w = len(i) / len(vi)
            total += float(l) * w
            for k in lg:
                logs[k] = logs.get(k, 0.0) + lg[k] * w
        return total, logs

    train_cfg = {**to_json_dict(cfg), "image_size": size, "task": task}
    loop = Loop("policy", model, train_cfg, batch, loss, evaluate)
    metrics = fit(loop, cfg.out, cfg.steps, cfg.lr, cfg.eval_every, cfg.resume, desc=f"train policy ({cfg.backbone})",
                  precision=cfg.precision, ema_decay=cfg.ema_decay)
    best, _ = load_model(cfg.out, "policy")
    calib = calibrate_gripper(best, valid, vi, va, cfg.gripper_quantile, cfg.release_quantile,  # type: ignore[arg-type]
                              cfg.release_open_quantile)
    write_calibration(cfg.out, "policy", calib)
    print(f"policy: best valid loss {metrics['best_valid']:.4f} at step {metrics['best_step']} "
          f"({metrics['train_time_s']:.0f} s); {describe(calib)}")
    return {**metrics, "calibration": calib}


def describe(calib: dict[str, Any]) -> str:
    return (f"close threshold {calib['gripper_threshold']:.3f} from {calib['close_moments']} held-out close moments, "
            f"release threshold {calib['release_threshold']:.3f} from {calib['carry_frames']} carrying frames"
            f" and {calib['release_moments']} release moments")


def recalibrate(cfg: CalibratePolicyConfig) -> dict[str, Any]:
    """``b2m calibrate policy``: the gripper thresholds of a trained run at other quantiles, as training computes them."""
    set_threads()
    model, run_cfg = load_model(cfg.run, "policy")

    def compute(split: Split) -> dict[str, Any]:
        vi, va = shifted_pairs(split.valid, int(run_cfg.get("train", {}).get("shift_actions", 0)))
        return calibrate_gripper(model, split.valid, vi, va, cfg.gripper_quantile,  # type: ignore[arg-type]
                                 cfg.release_quantile, cfg.release_open_quantile)

    calib = recalibrate_run(cfg.run, "policy", cfg.data, {f: getattr(cfg, f) for f in GRIPPER_QUANTILES}, compute)
    print(f"{cfg.run}: {describe(calib)}")
    return calib


@torch.no_grad()
def calibrate_gripper(model: BCPolicy, valid: FlatEpisodes, img: np.ndarray, act: np.ndarray, q: float,
                      release_q: float = 0.0, open_q: float = 0.0) -> dict[str, Any]:
    """The probabilities at which the policy commands "close" and, once closed, "open".

    A demonstration closes the gripper once, at the bottom of its descent, after several
    open-gripper frames that look almost the same. BC then learns p(close) of about
    1 / (frames at the bottom), well under 0.5 (medians of 0.16-0.33 on our held-out demos),
    and a 0.5 threshold makes it hover over the object without closing. The close threshold
    is the q-quantile of p(close) at held-out close moments (q = 0.1 by default: 0.25 left
    some runs hovering too); q = 0, or data without close moments (push), keep the authors' 0.5.

    Release needs its own threshold. While the gripper is closed, it opens when p(close)
    falls below the release threshold: the ``release_q``-quantile of p(close) over held-out
    carrying frames (closed, and the label keeps it closed), i.e. the highest threshold that
    at most that fraction of carrying frames would trip. A single close threshold far below
    BC's p(close) over the bin (0.11 for some seeds) never opened there; the release
    moments themselves are a worse guide, since in closed loop, and with shifted actions
    most of all, p(close) over the bin stays well above its value on the demonstrations.
    They do set a floor, though: the threshold is raised to at least the ``open_q``-quantile
    of p(close) at the held-out release moments (closed, and the label opens), so that at least
    this fraction of them would open. A BC trained on noisy (DART) demonstrations releases with
    p(close) near 0.7 (the median of its release moments), so the carrying frames alone put
    its threshold under that, and it carried the cylinder to the bin and held it there.
    open_q = 0 leaves the carrying frames alone to decide. release_q = 0, or data that never
    release (push), use the close threshold for both.
    """
    def p_close(mask: torch.Tensor) -> np.ndarray:
        i = img[mask.numpy()]
        return model.to_action(model(valid.to_float(i), valid.gripper[i]))[:, 3].numpy()

    closed_in, close_label = valid.gripper[img, 0] >= 0.5, valid.actions[act, 3] >= 0.5
    closes, carries, releases = ~closed_in & close_label, closed_in & close_label, closed_in & ~close_label
    n, n_carry, n_rel = int(closes.sum()), int(carries.sum()), int(releases.sum())
    out: dict[str, Any] = {"gripper_threshold": 0.5, "gripper_quantile": q, "close_moments": n,
                           "release_quantile": release_q, "release_open_quantile": open_q, "carry_frames": n_carry,
                           "release_moments": n_rel}
    if q > 0 and n > 0:
        p = p_close(closes)
        out.update(gripper_threshold=float(np.quantile(p, q)), p_close_median=float(np.median(p)))
    out["release_threshold"] = out["gripper_threshold"]
    if release_q > 0 and n_carry > 0 and n_rel > 0:
        carry_t = float(np.quantile(p_close(carries), release_q))
        open_t = float(np.quantile(p_close(releases), open_q)) if open_q > 0 else 0.0
        out.update(release_threshold=max(carry_t, open_t), release_carry_threshold=carry_t,
                   release_open_threshold=open_t)
    return out
