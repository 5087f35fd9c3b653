"""``b2m train density``: fit rho(z | o_0, g) to the frozen encoder's latents of demonstrations.

After training, eps (the gate's offset) is calibrated on held-out demonstrations and eta
(the recovery step) is set to the demonstrations' median step length; both are written to
the run's config.json under ``calibration``.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from b2m.config import CalibrateDensityConfig, EnsembleDensityConfig, TrainDensityConfig, to_json_dict
from b2m.data import Dataset, open_dataset
from b2m.data.arrays import FlatEpisodes
from b2m.models.checkpoint import RunError, load_model, read_run_config, save_model, write_json
from b2m.models.density import (DensityConfig, DensityEnsemble, DensityEnsembleConfig, DensityNet, density_loss,
                                gripper_context)
from b2m.recovery.policy import file_digest, require_fitted_to
from b2m.train.common import (Loop, fit, prepare_run_dir, recalibrate_run, require_demos, set_threads, start_run,
                              write_calibration)
from b2m.train.encoder import encode_all


def contexts(eps: FlatEpisodes, phases: int) -> torch.Tensor:
    """(N,) the density's gripper context of every step (see :func:`gripper_context`)."""
    return torch.from_numpy(gripper_context(eps.gripper[:, 0].numpy() >= 0.5, eps.ever_closed(), phases))


@torch.no_grad()
def log_rho(net: DensityNet, eps: FlatEpisodes, z: torch.Tensor, chunk: int = 512) -> np.ndarray:
    """log rho(z_t | o_0 of t's episode, g_t) for every step."""
    first = torch.as_tensor(eps.first_index)
    g = contexts(eps, net.cfg.phases)
    out = []
    for s in range(0, len(z), chunk):
        sl = slice(s, s + chunk)
        mix, _ = net(eps.to_float(first[sl]), g[sl])
        out.append(net.log_prob(mix, z[sl]))
    return torch.cat(out).numpy()


@torch.no_grad()
def o0_scores(net: DensityNet, valid: FlatEpisodes, z_valid: torch.Tensor, others: FlatEpisodes,
              n_others: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """log rho of every held-out step given its own o_0, (N,), and given each of ``n_others`` first images of
    ``others`` (spread over them; the same images for every step), (K, N). See :func:`o0_gain`."""
    g = contexts(valid, net.cfg.phases)

    def given(o0: torch.Tensor, sl: slice) -> torch.Tensor:  # log rho of the steps sl, all conditioned on o0 (1, 3, H, W)
        mix, _ = net(o0, g[sl], repeat=sl.stop - sl.start)  # the trunk runs once
        return net.log_prob(mix, z_valid[sl])

    episodes = [slice(int(s), int(s + n)) for s, n in zip(valid.starts, valid.lengths)]
    own = torch.cat([given(valid.to_float([sl.start]), sl) for sl in episodes])
    pick = np.unique(np.linspace(0, len(others.starts) - 1, min(n_others, len(others.starts))).round().astype(int))
    whole = slice(0, len(z_valid))
    swapped = torch.stack([given(others.to_float([int(others.starts[e])]), whole) for e in pick])
    return own.numpy(), swapped.numpy()


def o0_gain(net: DensityNet, valid: FlatEpisodes, z_valid: torch.Tensor, others: FlatEpisodes,
            n_others: int = 8) -> dict[str, float]:
    """How much the density reads o_0: log rho(z_t | its own o_0, g_t) - log rho(z_t | another episode's o_0, g_t).

    Over every held-out step and ``n_others`` first images of ``others`` (the training episodes, spread over
    them; the same images for every step). The median is in nats; 0 means the density ignores where the object
    stands and models the union of every episode's path, which is what the MDN fits first and, on some
    training seeds, never leaves (docs/results.md, "How much the density reads o_0"). ``swapped_lower`` is the
    fraction of (step, other image) pairs that the other image scores lower.
    """
    return summarise_o0(*o0_scores(net, valid, z_valid, others, n_others))


def summarise_o0(own: np.ndarray, swapped: np.ndarray) -> dict[str, float]:
    """:func:`o0_gain`'s figures from :func:`o0_scores`' (N,) and (K, N) log rho."""
    gain = (own[None] - swapped).reshape(-1)
    return {"o0_gain_nats_median": float(np.median(gain)), "swapped_lower": float((gain > 0).mean()),
            "o0_images": int(len(swapped))}


def calibrate(net: DensityNet, valid: FlatEpisodes, z_valid: torch.Tensor, train: FlatEpisodes, q: float,
              trim_episodes: int = 0) -> dict[str, Any]:
    """eps, the q-quantile of held-out log rho, and eta. ``trim_episodes`` K > 0 (`b2m calibrate density
    --trim-episodes`, not training's) leaves out, one at a time, the K held-out episodes that hold the most steps
    below eps before taking the quantile over the rest; they are recorded under ``left_out``."""
    if not 0 <= trim_episodes < len(valid.lengths):
        raise ValueError(f"--trim-episodes must be in [0, {len(valid.lengths) - 1}] (held-out episodes in this data: "
                         f"{len(valid.lengths)}), got {trim_episodes}")
    lr = log_rho(net, valid, z_valid)
    step = np.linalg.norm(train.actions[:, :3].numpy(), axis=1)
    keep, left_out = np.ones(len(lr), bool), []
    for _ in range(trim_episodes):
        top = eps_tail(lr, valid, float(np.quantile(lr[keep], q)), keep)["top_episode"]
        left_out.append(top)
        keep &= valid.episode_of != valid.names.index(top)
    eps = float(np.quantile(lr[keep], q))
    return {
        "quantile": q,
        "eps_log": eps,  # gate offset for sigmoid((log rho - eps) / tau)
        "eps_density": float(np.quantile(np.exp(lr[keep]), q)),  # for the paper-literal gate on rho
        "log_rho_valid_median": float(np.median(lr)),
        "eta": float(np.median(step[step > 0])),  # median demonstration step length (m)
        "tail": eps_tail(lr, valid, eps, keep),
        **({"trim_episodes": trim_episodes, "left_out": left_out} if trim_episodes else {}),
    }


def eps_tail(lr: np.ndarray, valid: FlatEpisodes, eps: float, keep: np.ndarray | None = None) -> dict[str, Any]:
    """Which held-out episodes hold the steps whose log rho (``lr``, (N,)) is below eps (of the steps ``keep``).

    A low quantile of a few episodes' steps is a few dozen steps, and one episode that the density
    models badly can hold all of them and so set eps alone (docs/results.md, "Where eps comes
    from"). ``top_share`` is the share of those steps in the episode that holds the most.
    """
    below = (lr < eps) if keep is None else (lr < eps) & keep
    counts = np.bincount(valid.episode_of[below], minlength=len(valid.lengths))
    top, n = int(np.argmax(counts)), int(below.sum())
    return {"steps_below": n, "episodes_below": int((counts > 0).sum()), "top_episode": valid.names[top],
            "top_steps": int(counts[top]), "top_share": float(counts[top] / n) if n else 0.0,
            "held_out_episodes": int(len(valid.lengths))}


def one_episode_note(tail: dict[str, Any] | None) -> str | None:
    """What training, `results.md` and `b2m diagnose density` say when one of two or more held-out episodes holds
    more than half of the steps below eps (an :func:`eps_tail`); None otherwise."""
    if not tail or tail.get("held_out_episodes", 2) < 2 or tail["top_share"] <= 0.5:
        return None
    return (f"one held-out episode, {tail['top_episode']}, holds {tail['top_steps']} of the {tail['steps_below']} "
            "held-out steps below eps, so eps is mostly its; look at its log rho with `b2m score`, or leave it out "
            "with `b2m calibrate density RUN --trim-episodes 1`")


def check_demos(ds: Dataset, path: Path, image_size: int, who: str) -> None:
    """A density is fitted to (and calibrated on) task demonstrations of its models' image size."""
    require_demos(ds, "the density is fitted to")
    if ds.image_shape[0] != image_size:
        raise ValueError(f"{path}: {ds.image_shape[0]} px images, but {who} expects {image_size} px")


def run(cfg: TrainDensityConfig) -> dict[str, Any]:
    encoder, _ = load_model(cfg.encoder, "encoder")
    digest = file_digest(Path(cfg.encoder) / "model.safetensors")

    kept = cfg.resume and (Path(cfg.out) / "config.json").exists()
    before = read_run_config(cfg.out, "density").get("encoder_digest") if kept else None
    if before not in (None, digest):  # the same path, but the encoder was retrained since
        raise RunError(f"{cfg.out}: was started on the latents of another encoder than the one now in {cfg.encoder}; "
                       "--resume would mix two latent spaces: retrain the density without --resume")

    def check(ds: Dataset) -> None:
        check_demos(ds, cfg.data, encoder.cfg.image_size, str(cfg.encoder))

    split = start_run(cfg, check)
    train, valid, size, task = split.train, split.valid, split.image_size, split.task
    z_train, z_valid = encode_all(encoder, train), encode_all(encoder, valid)  # E is frozen
    net = DensityNet(DensityConfig(image_size=size, n_components=cfg.n_components, hidden=cfg.hidden,
                                   decoder=cfg.recon_weight > 0,
                                   var_floor=cfg.var_floor, phases=cfg.phases, o0_mean_image=cfg.o0_mean_image))
    net.set_normalizer(z_train, train.to_float(torch.as_tensor(train.starts)) if cfg.o0_mean_image else None)
    net = net.to(memory_format=torch.channels_last)
    g_train = contexts(train, cfg.phases)

    n_ep = max(1, cfg.batch_size // cfg.steps_per_episode)

    def batch(rng: np.random.Generator):
        # n_ep episodes x steps_per_episode steps: the trunk runs once per distinct o_0.
        e = rng.integers(0, len(train.lengths), n_ep)
        t = (rng.random((n_ep, cfg.steps_per_episode)) * train.lengths[e, None]).astype(int)
        k = (train.starts[e, None] + t).reshape(-1)
        return train.to_float(train.starts[e]), g_train[k], z_train[k]

    def loss(b):
        o0, g, z = b
        return density_loss(net, o0, g, z, cfg.recon_weight, repeat=cfg.steps_per_episode)

    def evaluate():
        nll = -float(log_rho(net, valid, z_valid).mean())
        return nll, {"valid_nll": nll}

    calib: dict[str, Any] = {}
    train_cfg = {**to_json_dict(cfg), "image_size": size, "task": task}
    loop = Loop("density", net, train_cfg, batch, loss, evaluate,
                extra_config=lambda: {"encoder_run": str(Path(cfg.encoder).resolve()), "encoder_digest": digest,
                                      "calibration": calib})
    metrics = fit(loop, cfg.out, cfg.steps, cfg.lr, cfg.eval_every, cfg.resume, desc="train density",
                  precision=cfg.precision, warmup_steps=cfg.warmup_steps)
    best, _ = load_model(cfg.out, "density")
    calib.update(calibrate(best, valid, z_valid, train, cfg.calibration_quantile))
    write_calibration(cfg.out, "density", calib)
    # the kept model's reading of o_0, beside its loss curves (a diagnostic: nothing downstream reads it)
    metrics["o0"] = o0_gain(best, valid, z_valid, train)
    write_json(Path(cfg.out) / "metrics.json", metrics)
    print(f"density: best valid NLL {metrics['best_valid']:.3f} at step {metrics['best_step']}; {describe(calib)}; "
          f"reads o_0: {metrics['o0']['o0_gain_nats_median']:+.2f} nats over another episode's first image")
    return {**metrics, "calibration": calib}


def run_o0_gain(run: Path, encoder_run: Path, data: Path) -> dict[str, float]:
    """:func:`o0_gain` of a density run folder: from its metrics.json, or measured on ``data``'s held-out episodes
    for a run trained before training wrote it."""
    metrics = json.loads((Path(run) / "metrics.json").read_text())
    if "o0" in metrics:
        return metrics["o0"]
    net, _ = load_model(run, "density")
    encoder, _ = load_model(encoder_run, "encoder")
    with open_dataset(data) as ds:
        train, valid = FlatEpisodes.load(ds, ds.train), FlatEpisodes.load(ds, ds.valid)
    return o0_gain(net, valid, encode_all(encoder, valid), train)


def describe(calib: dict[str, Any]) -> str:
    text = f"eps = {calib['eps_log']:.3f} (q = {calib['quantile']}), eta = {calib['eta'] * 100:.2f} cm/step"
    if calib.get("left_out"):
        text += f" (held-out episodes left out: {', '.join(calib['left_out'])})"
    note = one_episode_note(calib.get("tail"))  # no tail: a run calibrated before it was recorded
    return text + (f" (warning: {note})" if note else "")


def fitted_encoder(run: Path, run_cfg: dict[str, Any], encoder: Path | None = None) -> Path:
    """The encoder run of a density run: ``encoder`` if given, else the one its config.json names (relative, then
    the absolute path it recorded, for a run used from another directory); refused unless its digest matches."""
    enc_path = Path(encoder) if encoder is not None else Path(run_cfg.get("train", {}).get("encoder", ""))
    if encoder is None and not (enc_path / "config.json").exists() and run_cfg.get("encoder_run"):
        enc_path = Path(run_cfg["encoder_run"])
    require_fitted_to(enc_path, run, run_cfg)
    return enc_path


def recalibrate(cfg: CalibrateDensityConfig) -> dict[str, Any]:
    """``b2m calibrate density``: eps of a trained density (or ensemble) run at another quantile, as training computes it."""
    set_threads()
    net, run_cfg = load_model(cfg.run, "density")
    made_by = EnsembleDensityConfig if isinstance(net, DensityEnsemble) else TrainDensityConfig
    q = cfg.quantile if cfg.quantile is not None else made_by.calibration_quantile
    enc_path = fitted_encoder(cfg.run, run_cfg, cfg.encoder)
    encoder, _ = load_model(enc_path, "encoder")

    @torch.no_grad()
    def compute(split) -> dict[str, Any]:
        return calibrate(net, split.valid, encode_all(encoder, split.valid), split.train, q, cfg.trim_episodes)

    calib = recalibrate_run(cfg.run, "density", cfg.data, {"calibration_quantile": q}, compute)
    print(f"{cfg.run}: {describe(calib)}")
    return calib


def weak_members(runs, member_nll: list[float], gap: float = 0.5) -> list[str]:
    """A warning for each member whose valid NLL is more than ``gap`` nats worse than the best member's.

    Such a member has usually not learned to read o_0 (its NLL stays near the marginal's), and it
    blurs the average: on the AMD machine's models an ensemble with two of them rescued 30% of
    the perturbed episodes, the best three of five seeds by valid NLL 36% (docs/results.md, "Choosing the members").
    """
    best = min(member_nll)
    return [f"warning: {run}: valid NLL {v:.3f} is {v - best:.2f} nats worse than the best member's ({best:.3f}); "
            "it may not have learned to read o_0. Consider training another seed in its place"
            for run, v in zip(runs, member_nll) if v - best > gap]


def run_ensemble(cfg: EnsembleDensityConfig) -> dict[str, Any]:
    """``b2m ensemble``: K density runs as one run folder, its eps calibrated afresh."""
    set_threads()
    digest = file_digest(Path(cfg.encoder) / "model.safetensors")
    members, model_cfgs, tasks = [], [], []
    for run in cfg.members:
        net, mcfg = load_model(run, "density")
        if isinstance(net, DensityEnsemble):
            raise ValueError(f"{run}: is already an ensemble; list its members instead")
        require_fitted_to(cfg.encoder, run, mcfg, digest)
        members.append(net)
        model_cfgs.append(asdict(net.cfg))  # with defaults filled in for runs older than a field
        tasks.append(mcfg.get("train", {}).get("task"))
    for run, m in zip(cfg.members[1:], model_cfgs[1:]):
        diff = sorted(k for k in set(m) | set(model_cfgs[0]) if m.get(k) != model_cfgs[0].get(k))
        if diff:
            raise ValueError(f"{run} and {cfg.members[0]} differ in {', '.join(diff)}; "
                             "an ensemble's members must share one architecture")
    encoder, _ = load_model(cfg.encoder, "encoder")
    with open_dataset(cfg.data) as ds:
        check_demos(ds, cfg.data, members[0].cfg.image_size, "the members")
        for run, task in zip(cfg.members, tasks):
            if task not in (None, ds.task):
                raise ValueError(f"{run}: was fitted to {task!r} demonstrations, but {cfg.data} holds {ds.task!r} ones; "
                                 "an ensemble's members and --data must be of one task")
        train, valid, task = FlatEpisodes.load(ds, ds.train), FlatEpisodes.load(ds, ds.valid), ds.task
    prepare_run_dir(cfg.out, resume=False, overwrite=cfg.overwrite)
    z_valid = encode_all(encoder, valid)
    runs = list(cfg.members)
    member_nll = [-float(log_rho(m, valid, z_valid).mean()) for m in members]
    if cfg.keep is not None:  # the best by valid NLL, best first
        kept = sorted(range(len(runs)), key=member_nll.__getitem__)[:cfg.keep]
        print(f"keeping {cfg.keep} of {len(runs)} members by valid NLL: "
              + ", ".join(f"{r} ({v:.3f}{'' if i in kept else ', left out'})" for i, (r, v) in enumerate(zip(runs, member_nll))))
        members, runs, member_nll = ([xs[i] for i in kept] for xs in (members, runs, member_nll))
    ens = DensityEnsemble(DensityEnsembleConfig(members=len(members), **asdict(members[0].cfg))).eval()
    for slot, net in zip(ens.members, members):
        slot.load_state_dict(net.state_dict())
    calib = calibrate(ens, valid, z_valid, train, cfg.calibration_quantile)
    nll = -float(log_rho(ens, valid, z_valid).mean())
    o0 = o0_gain(ens, valid, z_valid, train)
    member_o0 = [o0_gain(m, valid, z_valid, train)["o0_gain_nats_median"] for m in members]
    train_cfg = {**to_json_dict(cfg), "image_size": ens.cfg.image_size, "task": task}
    save_model(cfg.out, "density", ens, train_cfg,
               extra={"arch": "density-ensemble", "encoder_run": str(Path(cfg.encoder).resolve()),
                      "encoder_digest": digest, "calibration": calib})
    write_json(Path(cfg.out) / "metrics.json", {"valid_nll": nll, "member_valid_nll": member_nll,
                                                "members": [str(r) for r in runs], "o0": o0,
                                                "member_o0_gain_nats_median": member_o0})
    print(f"density ensemble of {len(members)}: valid NLL {nll:.3f} (members {', '.join(f'{v:.3f}' for v in member_nll)}); "
          f"{describe(calib)}; reads o_0: {o0['o0_gain_nats_median']:+.2f} nats (members "
          f"{', '.join(f'{v:+.2f}' for v in member_o0)})")
    for line in weak_members(runs, member_nll):
        print(line, file=sys.stderr)
    return {"valid_nll": nll, "member_valid_nll": member_nll, "calibration": calib}
