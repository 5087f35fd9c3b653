"""``b2m collect rollouts``: a policy's own successful rollouts, written as demonstrations.

Recovery brings BC back from states its demonstrations never covered. Each successful
perturbed BC+recovery rollout is therefore a demonstration of exactly what BC lacks: the
way back from a push. Kept in the dataset layout, appended to the original demonstrations,
they let BC learn that behaviour itself (filtered behaviour cloning on self-generated data;
no demonstrator is asked for labels). Only the steps the policy chose are kept: the forced
push and the pause are not the policy's actions and would teach BC to wander off.
"""

from __future__ import annotations

from typing import Any

from b2m.config import CollectRolloutsConfig
from b2m.data.dataset import DatasetError, DatasetWriter, open_dataset
from b2m.evaluate.rollout import run_episodes
from b2m.models.checkpoint import read_run_config


def _check_demos(cfg: CollectRolloutsConfig) -> dict[str, Any]:
    """The env_args the output inherits; refuse a demonstration set that cannot sit beside the rollouts."""
    size = read_run_config(cfg.policy, "policy")["model"]["image_size"]
    if cfg.demos is None:
        return {"task": cfg.task, "kind": "demos", "env_kwargs": {"image_size": size}}
    with open_dataset(cfg.demos) as ds:
        if ds.kind != "demos":
            raise DatasetError(f"{cfg.demos}: is {ds.kind!r} data; --demos takes a demonstration set "
                               "(`b2m collect demos`)")
        if ds.task != cfg.task:
            raise DatasetError(f"{cfg.demos}: holds {ds.task!r} demonstrations, but --task is {cfg.task!r}")
        if ds.image_shape[0] != size:
            raise DatasetError(f"{cfg.demos}: has {ds.image_shape[0]} px images, but {cfg.policy} sees {size} px; "
                               "pass the demonstrations the policy was trained on")
        return dict(ds.env_args)


def collect_rollouts(cfg: CollectRolloutsConfig) -> dict[str, Any]:
    env_args = _check_demos(cfg)
    ecfg = cfg.eval_config()
    method = "bc+r" if cfg.encoder else "bc"
    # Opened first, so that an existing --out is refused before any rollout runs; the .tmp is
    # removed if anything below fails.
    writer = DatasetWriter(cfg.out, {}, overwrite=cfg.overwrite)
    try:
        records = run_episodes(ecfg, capture=True, desc=f"rollouts {cfg.task} {cfg.condition} {method}")
        kept = [r for r in records if (r["success"] or cfg.keep_failures) and len(r["steps"]["actions"]) > 0]
        kept = kept[:cfg.max_kept]  # None keeps them all
        if not kept and cfg.demos is None:
            raise ValueError(f"none of the {cfg.episodes} rollouts succeeded, so there is nothing to write; "
                             "run more --episodes, or pass --keep-failures")
        source = {"policy": str(cfg.policy), "encoder": str(cfg.encoder) if cfg.encoder else None,
                  "density": str(cfg.density) if cfg.density else None, "condition": cfg.condition,
                  "seed": cfg.seed, "episodes": cfg.episodes, "max_kept": cfg.max_kept, "kept": len(kept),
                  "successes": sum(r["success"] for r in records)}
        env_args.pop("b2m_version", None)  # the writer stamps its own
        writer.set_env_args({**env_args, "rollouts": [*env_args.get("rollouts", []), source]})
        train, valid = [], []
        n_demos = 0
        if cfg.demos is not None:
            with open_dataset(cfg.demos) as ds:
                in_valid, in_train = set(ds.valid), set(ds.train)
                for ep in ds.iter_episodes():
                    name = writer.add(ep.arrays(), ep.attrs)
                    if ep.name in in_valid:
                        valid.append(name)
                    elif ep.name in in_train:
                        train.append(name)
                    n_demos += 1
        for r in kept:
            attrs = {"seed": r["seed"], "success": r["success"], "source": f"rollout:{method}:{cfg.condition}",
                     "takeover_step": r["takeover_step"]}
            for k in ("grasp_success", "drop_success", "theta"):
                if k in r:
                    attrs[k] = r[k]
            train.append(writer.add(r["steps"], attrs))
        if cfg.demos is None:
            path = writer.finish(cfg.valid_fraction, cfg.seed)
        else:
            path = writer.finish_with_masks(train, valid)
    except BaseException:
        writer.abort()
        raise
    return {"path": str(path), "demos": n_demos, **source,
            "rollout_steps": int(sum(len(r["steps"]["actions"]) for r in kept))}


def run(cfg: CollectRolloutsConfig) -> dict[str, Any]:
    r = collect_rollouts(cfg)
    print(f"wrote {r['path']}: {r['demos']} episodes of --demos + {r['kept']} of {r['episodes']} new rollouts "
          f"({r['successes']} successful, {r['rollout_steps']} steps kept)")
    return r
