"""Run folders: ``config.json`` + ``model.safetensors`` (+ ``metrics.json``).

Nothing is ever unpickled: weights come from safetensors, configs from JSON.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from b2m.models.density import DensityConfig, DensityEnsemble, DensityEnsembleConfig, DensityNet
from b2m.models.encoder import Encoder, EncoderConfig
from b2m.models.policy import BCPolicy, PolicyConfig

# kind -> (module class, its config dataclass)
MODEL_KINDS: dict[str, tuple[type[torch.nn.Module], type]] = {
    "encoder": (Encoder, EncoderConfig),
    "policy": (BCPolicy, PolicyConfig),
    "density": (DensityNet, DensityConfig),
}
# config.json "arch" -> another architecture of the same kind (read by the same consumers)
MODEL_ARCHS: dict[str, tuple[type[torch.nn.Module], type]] = {
    "density-ensemble": (DensityEnsemble, DensityEnsembleConfig),
}


class RunError(ValueError):
    """A run folder that cannot be used; the message names the folder, the problem and the fix."""


def write_text(path: Path, text: str) -> None:
    """Atomic: write a sibling temp file, then rename it over ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_json(path: Path, obj: Any) -> None:
    """Atomic, as :func:`write_text`."""
    write_text(path, json.dumps(obj, indent=2, default=str))


def save_tensors(path: Path, tensors: dict[str, torch.Tensor]) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(tmp))
    os.replace(tmp, path)


def read_run_config(run_dir: str | os.PathLike, kind: str | None = None) -> dict[str, Any]:
    run_dir = Path(run_dir)
    hint = {"encoder": "b2m train encoder", "policy": "b2m train policy", "density": "b2m train density"}
    fix = f"train it with `{hint[kind]}`" if kind else "train it with `b2m train ...`"
    if run_dir.is_file():  # a file inside a run (its model.safetensors), or a dataset, given for the run
        inside = run_dir.parent if (run_dir.parent / "config.json").exists() else None
        raise RunError(f"{run_dir}: is a file; pass a run folder" + (f" (here: {inside})" if inside else f", or {fix}"))
    if not run_dir.is_dir():
        raise RunError(f"{run_dir}: no such run folder; {fix}")
    cfg_path = run_dir / "config.json"
    if not cfg_path.exists():
        raise RunError(f"{run_dir}: config.json is missing, so this is not a finished run; {fix}")
    try:
        cfg = json.loads(cfg_path.read_text())
    except json.JSONDecodeError as e:
        raise RunError(f"{cfg_path}: not valid JSON ({e}); {fix} again") from e
    if kind is not None and cfg.get("kind") != kind:
        raise RunError(f"{run_dir}: is {_a(cfg.get('kind'))} run, but {_a(kind)} run was expected; "
                       f"pass the folder written by `{hint[kind]}`")
    if not (run_dir / "model.safetensors").exists():
        raise RunError(f"{run_dir}: model.safetensors is missing (training never finished an evaluation); {fix}")
    return cfg


def save_model(run_dir: Path, kind: str, model: torch.nn.Module, train_cfg: dict[str, Any], extra: dict | None = None) -> None:
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    save_tensors(run_dir / "model.safetensors", model.state_dict())
    write_json(run_dir / "config.json", {"kind": kind, "model": asdict(model.cfg), "train": train_cfg, **(extra or {})})


def load_model(run_dir: str | os.PathLike, kind: str) -> tuple[torch.nn.Module, dict[str, Any]]:
    """Rebuild the model of a run folder from its JSON config and safetensors weights."""
    run_dir = Path(run_dir)
    cfg = read_run_config(run_dir, kind)
    where = run_dir / "config.json"
    arch = cfg.get("arch")
    if arch is not None and arch not in MODEL_ARCHS:
        raise RunError(f"{where}: unknown \"arch\" {arch!r} (known: {', '.join(sorted(MODEL_ARCHS))}); "
                       "was it written by a newer b2m? Retrain the run, or upgrade b2m")
    if not isinstance(cfg.get("model"), dict):
        raise RunError(f"{where}: has no \"model\" section, so the architecture is unknown; "
                       "it was not written by `b2m train`, or was edited: retrain the run")
    cls, cfg_cls = MODEL_ARCHS[arch] if arch is not None else MODEL_KINDS[kind]
    names = {f.name for f in fields(cfg_cls)}
    try:
        model_cfg = cfg_cls(**{k: v for k, v in cfg["model"].items() if k in names})
        model = cls(model_cfg)
    except (TypeError, ValueError) as e:  # a value edited to something the model cannot be built with
        raise RunError(f"{where}: its \"model\" section does not describe a buildable {kind} model ({e}); "
                       "retrain the run") from e
    try:
        state = load_file(str(run_dir / "model.safetensors"))
        model.load_state_dict(state)
    except Exception as e:  # truncated file, or weights of another architecture
        raise RunError(f"{run_dir / 'model.safetensors'}: cannot be loaded into {'an' if kind[0] in 'aeiou' else 'a'} {kind} model ({e}); retrain the run") from e
    # The images come channels_last (as_image_batch), as in training. Weights loaded into a fresh
    # module are contiguous, and every call then paid for the mismatch: at batch 1 the ResNet18
    # BC's forward took 7.5-7.9 ms instead of 4.1-4.2 (Intel), for bit-identical outputs.
    model.eval().to(memory_format=torch.channels_last)
    return model, cfg


def _a(kind: object) -> str:
    """The kind with its article: "an 'encoder'", "a 'policy'"."""
    return f"{'an' if str(kind)[:1] in 'aeiou' else 'a'} {kind!r}"
