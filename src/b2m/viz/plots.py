"""The reproduction's figures: density slices with the recovery field, traces, success bars, videos."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Patch
import numpy as np
import torch

from b2m.envs import scene
from b2m.viz.media import write_gif


def _save(fig, path: Path) -> Path:
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


def density_slice(recovery, first_obs: dict[str, Any], heights: dict[int, float], path: Path, n: int = 41) -> Path:
    """log rho over the table plane (latent x-y) at a height per gripper state, with pi_R's directions."""
    recovery.reset(first_obs)
    home = scene.HOME_POS
    xs = np.linspace(scene.WORKSPACE_LOW[0], scene.WORKSPACE_HIGH[0], n) - home[0]
    ys = np.linspace(scene.WORKSPACE_LOW[1], scene.WORKSPACE_HIGH[1], n) - home[1]
    X, Y = np.meshgrid(xs, ys)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, g in zip(axes, (0, 1)):
        z = torch.tensor(np.stack([X.ravel(), Y.ravel(), np.full(X.size, heights[g])], 1), dtype=torch.float32,
                         requires_grad=True)
        lp = recovery.density.log_prob(recovery.mixture(g, batch=z.shape[0]), z)
        (grad,) = torch.autograd.grad(lp.sum(), z)
        L = lp.detach().numpy().reshape(X.shape)
        G = grad.numpy()[:, :2].reshape(*X.shape, 2)
        norm = np.linalg.norm(G, axis=-1, keepdims=True) + 1e-12
        im = ax.imshow(np.clip(L, np.percentile(L, 5), None), origin="lower", extent=[xs[0], xs[-1], ys[0], ys[-1]],
                       cmap="viridis", aspect="equal")
        k = slice(None, None, 3)
        U = G / norm
        ax.quiver(X[k, k], Y[k, k], U[k, k, 0], U[k, k, 1], color="white", scale=30, width=0.004)
        b = scene.BIN_POS[:2] - home[:2]
        ax.add_patch(plt.Circle(b, scene.BIN_INNER_RADIUS, fill=False, color="gold", lw=1.5))
        ax.plot(0, 0, "r*", ms=9)
        ax.set_title(f"log rho(z | o_0, g={g}) at z_z = {heights[g] * 100:.1f} cm\narrows: pi_R direction", fontsize=10)
        ax.set_xlabel("z_x (m)")
        ax.set_ylabel("z_y (m)")
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.tight_layout()
    return _save(fig, path)


def demo_density_slice(recovery, ds, path: Path) -> Path:
    """:func:`density_slice` for the first held-out episode of demonstrations ``ds`` (an open
    :class:`b2m.data.Dataset`), at each gripper state's median demonstrated height above the start."""
    ep = ds.episode(ds.valid[0] if ds.valid else ds.episodes[0])
    eps = [ds.episode(n) for n in ds.episodes]
    heights = {}
    for g in (0, 1):
        zs = np.concatenate([e.ee_pos[e.gripper[:, 0] == g, 2] - e.ee_pos[0, 2] for e in eps])
        heights[g] = float(np.median(zs)) if len(zs) else 0.0
    return density_slice(recovery, {"image": ep.image[0], "gripper": ep.gripper[0]}, heights, path)


def log_rho_histograms(path: Path, own: np.ndarray, swapped: np.ndarray, eps: float | None,
                       probes: tuple[np.ndarray, np.ndarray, float] | None = None) -> Path:
    """Left: log rho of held-out demonstration steps given their own o_0 and given other episodes' first images
    (a density that ignores o_0 draws the two alike). Right, with ``probes`` = (in, displaced, AUROC): log rho of
    demonstrated states and of the same states displaced 5-15 cm. The gate's eps is the dashed line."""
    panels = 1 + (probes is not None)
    fig, axes = plt.subplots(1, panels, figsize=(5.5 * panels, 3.8), squeeze=False)
    lo, hi = np.percentile(np.r_[own, swapped.ravel()], [0.5, 100])
    series = [(axes[0][0], [(own, "own o_0", "tab:blue"), (swapped.ravel(), "another episode's o_0", "tab:orange")],
               f"held-out steps: reads o_0 by {np.median(own[None] - swapped):+.2f} nats (median)")]
    if probes is not None:
        inside, out, auc = probes
        lo = min(lo, np.percentile(out, 0.5))
        series.append((axes[0][1], [(inside, "demonstrated state", "tab:blue"), (out, "displaced 5-15 cm", "tab:red")],
                       f"env probes: AUROC {auc:.3f}"))
    bins = np.linspace(lo, hi, 50)
    for ax, data, title in series:
        for values, label, color in data:
            ax.hist(np.clip(values, lo, hi), bins=bins, density=True, alpha=0.5, color=color, label=label)
        if eps is not None:
            ax.axvline(eps, color="k", ls="--", lw=1, label=f"gate eps {eps:.2f}")
        ax.set_xlabel("log rho (values below the axis are drawn at its left end)")
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def forced_spans(perturbed) -> list[tuple[int, int]]:
    """[(first, end)) of each run of True in a per-step ``perturbed`` trace."""
    pert = np.r_[False, np.asarray(perturbed, bool), False].astype(int)
    edges = np.flatnonzero(np.diff(pert))  # rising edges at a run's first step, falling ones one past its last
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def traces(bc_eps: list[dict], bcr_eps: list[dict], path: Path) -> Path:
    """rho_bar and distance to the demonstration manifold over time, BC against BC+recovery."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for eps, color, name in ((bc_eps, "tab:red", "BC"), (bcr_eps, "tab:blue", "BC+recovery")):
        for j, ep in enumerate(eps):
            tr = ep["trace"]
            lab = name if j == 0 else None
            axes[0].plot(tr["rho_bar"], color=color, alpha=0.7, label=lab)
            axes[1].plot(np.array(tr["dist"]) * 100, color=color, alpha=0.7, label=lab)
    # the push may begin mid-episode (trigger 'grasp'), at another step in each episode
    spans = {span for ep in bcr_eps for span in forced_spans(ep["trace"]["perturbed"])}
    for ax in axes:
        for k, (a, b) in enumerate(sorted(spans)):
            ax.axvspan(a, b, color="0.9", label="perturbation" if ax is axes[0] and k == 0 else None)
    axes[0].set_ylabel("rho_bar")
    axes[1].set_ylabel("distance to demos (cm)")
    axes[1].set_xlabel("step")
    axes[0].legend(fontsize=8)
    axes[0].set_title("perturbed episodes (rho_bar of BC computed with the same encoder and density)")
    fig.tight_layout()
    return _save(fig, path)


def log_rho_over_time(episodes: list[dict[str, Any]], eps: float, all_log_rho: np.ndarray, path: Path) -> Path:
    """``b2m score``'s figure: log rho over each episode's steps, and its histogram over all steps, with eps."""
    fig, (ax, hx) = plt.subplots(1, 2, figsize=(11, 3.8), gridspec_kw={"width_ratios": [2.2, 1]})
    for ep in episodes:
        ok = ep.get("success")
        ax.plot(ep["log_rho"], lw=1.2, alpha=0.8, label=f"{ep['name']}" + ("" if ok is None else f" ({'ok' if ok else 'fail'})"))
    for a in (ax, hx):
        (a.axhline if a is ax else a.axvline)(eps, color="k", ls="--", lw=1)
    ax.set_xlabel("step")
    ax.set_ylabel("log rho(E(s) | o_0, g)")
    ax.set_title("per episode; dashed: gate offset eps (rho_bar = 0.5)", fontsize=10)
    if len(episodes) <= 10:
        ax.legend(fontsize=7, ncol=2)
    lo = np.percentile(all_log_rho, 0.5)
    hx.hist(np.clip(all_log_rho, lo, None), bins=60, color="tab:blue")
    hx.set_xlabel("log rho, all steps")
    hx.set_ylabel("steps")
    ax.set_ylim(bottom=min(lo, eps - 1))
    fig.tight_layout()
    return _save(fig, path)


def success_bars(rows: list[dict[str, Any]], path: Path) -> Path:
    """rows: {label, rate, ci95: [lo, hi]}."""
    fig, ax = plt.subplots(figsize=(max(6, 0.55 * len(rows)), 4))
    x = np.arange(len(rows))
    rates = np.array([r["rate"] for r in rows]) * 100
    lo = rates - np.array([r["ci95"][0] for r in rows]) * 100  # wilson() is exact at 0/n and n/n, so never < 0
    hi = np.array([r["ci95"][1] for r in rows]) * 100 - rates
    def kind(label: str) -> str:  # labels end with the method: BC, BC+R, BC+R <variant> or expert
        return "BC" if label.endswith("BC") else "BC+R" if label.endswith("BC+R") else \
            "BC+R, b2m's variants" if "BC+R " in label else "demonstrator"
    palette = {"BC": "tab:red", "BC+R": "tab:blue", "BC+R, b2m's variants": "tab:purple", "demonstrator": "0.5"}
    kinds = [kind(r["label"]) for r in rows]
    ax.bar(x, rates, yerr=[lo, hi], capsize=3, color=[palette[k] for k in kinds])
    ax.legend(handles=[Patch(color=palette[k], label=k) for k in palette if k in kinds], fontsize=8, ncol=4,
              loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)  # above the axes: bars reach 100%
    ax.set_xticks(x, [r["label"] for r in rows], rotation=60, ha="right", fontsize=8)
    ax.set_ylabel("success % (95% Wilson CI)")
    ax.set_ylim(0, 105)
    fig.tight_layout()
    return _save(fig, path)


def _rho_bar_strip(frame: np.ndarray, rho_bar: float | None, scale: int) -> np.ndarray:
    f = frame.repeat(scale, 0).repeat(scale, 1)
    bar = np.full((8, f.shape[1], 3), 40, np.uint8)
    if rho_bar is not None:
        w = int(round(rho_bar * f.shape[1]))
        bar[:, :w] = (np.array([230, 60, 50]) * (1 - rho_bar) + np.array([60, 200, 80]) * rho_bar).astype(np.uint8)
    return np.concatenate([f, bar], 0)


def _caption(frame: np.ndarray, text: str) -> np.ndarray:
    """``text`` in white on a dark band over the top of ``frame``: who acts, the step, whether the push is on."""
    from PIL import Image, ImageDraw

    im = Image.fromarray(frame)
    draw = ImageDraw.Draw(im)
    draw.rectangle((0, 0, im.width, 13), fill=(30, 30, 30))
    draw.text((3, 1), text, fill=(255, 255, 255))
    return np.asarray(im)


def _episode_frame(ep: dict, t: int, label: str, scale: int, ended: bool = False) -> np.ndarray:
    """Step ``t`` of a recorded episode, upscaled, captioned (who acts, the step, the push) over a rho_bar strip."""
    rb = ep["trace"]["rho_bar"][t] if ep["trace"]["rho_bar"] else None
    pushed = bool(ep["trace"].get("perturbed", [False] * (t + 1))[t])
    text = f"{label}  t={t}" + ("  pushed" if pushed else "") + ("  (ended)" if ended else "")
    frame = np.ascontiguousarray(ep["frames"][t]).repeat(scale, 0).repeat(scale, 1)
    return _rho_bar_strip(_caption(frame, text), rb, 1)


def episode_video(ep: dict, path: Path, label: str, scale: int = 3) -> Path:
    """GIF of one recorded episode; the bar under each frame is rho_bar (green = 1; none for a policy without a
    gate), and the last frame says whether the episode succeeded."""
    T = len(ep["frames"])
    out = [_episode_frame(ep, t, label, scale) for t in range(T)]
    out[-1] = _caption(out[-1], f"{label}  t={T - 1}  " + ("success" if ep.get("success") else "failure"))
    return write_gif(path, out, fps=10, upscale=1)


def side_by_side_video(left: dict, right: dict, path: Path, scale: int = 3,
                       labels: tuple[str, str] = ("BC", "BC + recovery")) -> Path:
    """GIF: BC (left) and BC+recovery (right) on the same seed; the bar under each frame is rho_bar (green = 1)."""
    T = max(len(left["frames"]), len(right["frames"]))
    out = []
    for t in range(T):
        row = [_episode_frame(ep, min(t, len(ep["frames"]) - 1), label, scale, ended=t >= len(ep["frames"]))
               for ep, label in zip((left, right), labels)]
        sep = np.full((row[0].shape[0], 4, 3), 255, np.uint8)
        out.append(np.concatenate([row[0], sep, row[1]], 1))
    return write_gif(path, out, fps=10, upscale=1)
