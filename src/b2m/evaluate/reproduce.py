"""``b2m reproduce``: the paper's experiments from nothing, as cached stages.

Each stage (collect, train, eval) hashes its config together with the hashes of the stages
it reads; a finished stage writes ``<output>.stage.json`` holding that hash and is skipped
on a rerun unless ``--force``. A stage's outputs are written atomically, so an interrupted
run resumes at the stage it was in, and a training stage from its last evaluation.

The marker also holds digests of what the stage wrote and of what it read. So a stage whose
inputs were remade with other contents (an upstream run retrained on another CPU, say) runs
again rather than report results of files that are gone, and an output replaced by hand
(``b2m train ... --overwrite`` or ``b2m calibrate`` into the results folder) is refused
rather than overwritten or silently reported.
"""

from __future__ import annotations

import hashlib
import json
import platform
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

import b2m
from b2m import config as C
from b2m.models.checkpoint import RunError, write_json
from b2m.recovery.policy import file_digest

PAPER = {  # Tables I and II of the paper (real robot, 20 trials each)
    ("pick-and-drop", "nominal"): {"BC": {"grasp": 0.25, "drop": 0.25}, "BC+R": {"grasp": 0.70, "drop": 0.55}},
    ("pick-and-drop", "shifted"): {"BC": {"grasp": 0.0, "drop": 0.0}, "BC+R": {"grasp": 0.70, "drop": 0.50}},
    ("pick-and-drop", "perturbed"): {"BC": {"grasp": 0.30, "drop": 0.10}, "BC+R": {"grasp": 1.00, "drop": 0.70}},
    ("push", "nominal"): {"BC": {"complete": 0.20}, "BC+R": {"complete": 0.25}},
}


@dataclass(frozen=True)
class Preset:
    explore_episodes: int
    explore_steps: int
    pick_demos: int
    push_demos: int
    encoder_steps: int
    policy_steps: int
    density_steps: int
    eval_episodes: int
    batch_size: int = 64
    eval_every: int = 250
    encoder_channels: int = 64  # as `b2m train encoder --channels`: the paper's 64, or fewer for a faster first look
    videos: int = 2
    policy_backbone: str = "cnn"
    policy_precision: str = "auto"  # as `b2m train policy --precision`
    density_seeds: int = 1  # > 1: that many density seeds per task, averaged by `b2m ensemble`
    density_keep: int | None = None  # with density_seeds > 1: average only the best this many by valid NLL (--keep)
    density_hidden: int = 16  # as `b2m train density --hidden`: the paper's 16 units after the o_0 trunk, or b2m's 64
    blend: str = "linear"  # BC+R's blend, as in `b2m eval --blend`: the paper's, so that BC+R is the paper's method
    # More BC+R rows ("BC+R tangent", ...), the same BC, encoder and density with one of b2m's variants each
    # (EXTRA_ROWS), beside the paper's method.
    extra_rows: tuple[str, ...] = ("tangent", "persist", "debounced")
    # > 0: the BCs train on demonstrations collected with this std (m per axis) of noise injected into every step
    # (DART, `b2m collect demos --inject-noise`); the density, the encoder's diagnostics, the manifold and the
    # demonstrator row keep the clean demonstrations (docs/results.md: a density fitted to the noisy ones hurts).
    bc_inject_noise: float = 0.0
    # > 0: the pick-and-drop BCs train on demonstrations that come in to the cylinder from a random side, through a
    # point this far from it (`b2m collect demos --via-radius`); the rest as with bc_inject_noise (push has no such way in).
    bc_via_radius: float = 0.0
    # `b2m diagnose density --probes` of each task's density: the OOD AUROC over 2x this many probe pairs and recovery
    # alone from this many displaced states, as `benchmarks/bench_method.py` counts them
    density_probes: int = 100
    caveat: str = ""  # said first in results.md: what this preset's numbers cannot show


# The extra rows' `b2m eval` settings, and what results.md says of each.
EXTRA_ROWS: dict[str, tuple[dict[str, Any], str]] = {
    "tangent": ({"blend": "tangent"}, "the `tangent` blend (b2m's own, not the paper's: `b2m eval --blend tangent`; "
                                      "see the README)"),
    "persist": ({"blend": "linear", "gate_persist": 3},
                "the paper's linear blend and a gate that acts only on a dip of log rho that lasts 3 steps (b2m's own, "
                "not the paper's: `b2m eval --gate-persist 3`; see the README)"),
    # Both of b2m's variants, with the gate debounced on both edges: the waiting gate alone hands back to BC on a
    # single reading on the data and so cuts recoveries short (docs/results.md, "A gate that also waits to hand
    # back"); the release keeps recovery in charge until 3 readings in a row are on the data.
    "debounced": ({"blend": "tangent", "gate_persist": 3, "gate_release": 3},
                  "the `tangent` blend and a gate debounced on both edges: recovery takes over after 3 readings "
                  "of log rho below eps in a row and hands back after 3 at or above it in a row (b2m's own, not "
                  "the paper's: `b2m eval --blend tangent --gate-persist 3 --gate-release 3`; see the README)"),
}


# What results.md says first for the small presets.
SMALL_PRESET = ("**This preset is too small to show the method's effect:** its encoder, BCs and densities train "
                "on a fraction of the paper's data and steps, so BC and BC+R may both fail every episode. It shows "
                "every stage, table, plot and video; the `paper` preset makes the measurements.")

PAPER_PRESET = Preset(6, 800, 120, 60, 3000, 5000, 4000, 100)
PRESETS = {
    "paper": PAPER_PRESET,
    # The paper's BC backbone. 1250 steps of ResNet18 take ~11 min per BC here in fp32 (docs/results.md).
    "paper-resnet18": replace(PAPER_PRESET, policy_steps=1250, policy_backbone="resnet18", policy_precision="fp32"),
    # b2m's best measured recovery (docs/results.md, "A density ensemble"): per task, the best 3 of 5 density
    # seeds by valid NLL (docs/results.md, "Choosing the members"), averaged, and the tangent blend.
    "paper-ensemble": replace(PAPER_PRESET, density_seeds=5, density_keep=3, blend="tangent", extra_rows=()),
    # Beyond the paper's protocol: the same, with BCs trained on noise-injected demonstrations (docs/results.md,
    # "Noise injection while collecting (DART) against recovery"): BC comes back from the push by itself in about
    # half the episodes, and recovery adds to it.
    "paper-dart": replace(PAPER_PRESET, bc_inject_noise=0.01),
    # Beyond the paper's protocol: the pick-and-drop BCs on demonstrations that come in from every side (docs/results.md,
    # "Beyond the paper: demonstrations that come in from every side"): a clean BC lines up only along the way its
    # demonstrations come in.
    "paper-via": replace(PAPER_PRESET, bc_via_radius=0.06),
    # b2m's wider FC after the density's o_0 trunk (docs/results.md, "The density's o_0 trunk"): the paper's 16 units
    # keep 1-6 alive; 64 reads o_0 on every seed and drops more at nominal, but rescues less after a push on average.
    "paper-hidden64": replace(PAPER_PRESET, density_hidden=64),
    # A first look at every stage, plot and video, not at the method's effect: its 20-episode cells on 40
    # demonstrations mean little. On 2 AMD cores without AMX it took 5.7 min with 400 BC steps and the tangent
    # row (18 cells), and 4.7 min with 300 BC steps and the paper's rows only (docs/results.md, "`quick` now
    # fits in 5 minutes").
    "quick": Preset(6, 300, 40, 20, 400, 300, 400, 20, eval_every=100, encoder_channels=32, extra_rows=(),
                    density_probes=20, caveat=SMALL_PRESET),
    "smoke": Preset(2, 30, 3, 2, 6, 6, 6, 2, batch_size=8, eval_every=6, videos=1, density_probes=2,
                    caveat=SMALL_PRESET),
}


# Config fields added after results folders were made, each with the value that behaves as before it existed.
# At that value the field stays out of the stage hash, so existing folders keep their finished stages.
# A dotted name is a field of a nested config (EvalConfig.perturbation).
HASH_NEUTRAL: dict[tuple[str, str], Any] = {("TrainEncoderConfig", "augment_shift"): 0,
                                             ("TrainEncoderConfig", "select_on"): "loss",
                                             ("TrainEncoderConfig", "warmup_steps"): 0,
                                             ("TrainDensityConfig", "warmup_steps"): 0,
                                             ("TrainDensityConfig", "hidden"): 16,
                                             ("TrainPolicyConfig", "ema_decay"): 0.0,
                                             ("TrainPolicyConfig", "action_modes"): 1,
                                             ("TrainPolicyConfig", "release_open_quantile"): 0.0,
                                             ("EvalConfig", "gate_hysteresis"): 0.0,
                                             ("EvalConfig", "gate_release"): 1,
                                             ("EvalConfig", "action_noise"): 0.0,
                                             ("CollectDemosConfig", "inject_noise"): 0.0,
                                             ("CollectDemosConfig", "via_radius"): 0.0,
                                             ("EvalConfig", "perturbation.trigger"): "step",
                                             ("EvalConfig", "perturbation.gripper"): "open"}

# Changes of behaviour that no config field shows, each with the configs it affects: its tag is hashed into those
# stages, so that results folders made before the change rerun them (and only them) instead of reporting the old
# behaviour's results. (config class, applies to this config as hashed?, tag)
REVISIONS: list[tuple[str, Callable[[dict[str, Any]], bool], str]] = [
    ("EvalConfig", lambda d: d.get("gate_persist", 1) > 1, "gate-persist window starts full (2026-12-14)"),
]


def resumed(cfg: Any) -> Any:
    """A training config as ``--resume`` of its own run folder."""
    return replace(cfg, resume=True, overwrite=False)


def output_digest(output: Path) -> str:
    """What later stages read of a stage's output: the file's bytes, and for a run's weights also the calibration
    in the run's config.json (eps, BC's thresholds), which `b2m calibrate` rewrites without touching the weights.
    ``"<file>"`` or ``"<file>:<calibration>"``."""
    d = file_digest(output)
    if output.name == "model.safetensors":
        cal = json.loads((output.parent / "config.json").read_text()).get("calibration")
        d += ":" + hashlib.sha256(json.dumps(cal, sort_keys=True).encode()).hexdigest()[:16]
    return d


class Pipeline:
    def __init__(self, cfg: C.ReproduceConfig) -> None:
        self.cfg, self.p = cfg, PRESETS[cfg.preset]
        self.out = Path(cfg.out)
        if self.out.is_file():
            raise ValueError(f"{self.out}: is a file; --out names the results folder (made if missing)")
        self.out.mkdir(parents=True, exist_ok=True)
        for d in ("data", "runs", "evals", "plots", "videos"):
            (self.out / d).mkdir(exist_ok=True)
        self.log_path = self.out / "run.log"
        self.hashes: dict[str, str] = {}
        self.digests: dict[str, str] = {}  # per stage, output_digest of what it wrote
        self.stage_wall: dict[str, float] = {}  # seconds per stage, cached ones as they took when they ran

    def log(self, msg: str) -> None:
        line = f"{time.strftime('%Y-%m-%d %H:%M:%S')}  {msg}"
        print(line, flush=True)
        with self.log_path.open("a") as f:
            f.write(line + "\n")

    def stage(self, name: str, output: Path, cfg: Any, fn: Callable[[], Any], deps: tuple[str, ...] = (),
              recalibrate: tuple[tuple[str, ...], Callable[[], Any]] | None = None,
              resume: Callable[[], Any] | None = None) -> str:
        """Run ``fn`` unless ``output`` was made by the same config from the same upstream outputs (by hash, and by
        the digests in the marker; an output changed by hand is refused, see ``require_unchanged``).

        ``recalibrate`` = (fields, refresh) for a training stage: when ``output`` was made by a
        config that differs from ``cfg`` only in those fields (calibration quantiles, which
        never change the weights), ``refresh()`` recalibrates the run in seconds instead of
        ``fn()`` retraining it.

        ``resume`` (a training stage's ``--resume``) continues a run of this very stage that was interrupted: same
        hash, same inputs, and a checkpoint in the folder. Resuming is bit-for-bit an uninterrupted run, so an
        interruption costs at most one evaluation interval of training instead of the whole stage.
        """
        h = self.stage_hash(cfg, deps)
        marker = output.with_name(output.name + ".stage.json")
        done = json.loads(marker.read_text()) if marker.exists() else {}
        inputs = {d: self.digests[d] for d in deps}
        # upstream stages whose output is no longer what this one read (remade on another CPU, recalibrated, ...)
        changed = [d for d, v in done.get("inputs", {}).items() if inputs.get(d, v) != v]
        exists = not self.cfg.force and output.exists()
        now = output_digest(output) if exists else None
        recalibrated_by_hand = exists and self.require_unchanged(name, output, done, now)
        if exists and done.get("hash") == h and not changed and not recalibrated_by_hand and not done.get("running"):
            self.log(f"[cached] {name} ({h})")
            self.stage_wall[name] = float(done.get("wall_s", 0.0))
            self.hashes[name], self.digests[name] = h, now
            if "output" not in done or "inputs" not in done:  # a marker from before digests: record them now
                write_json(marker, {**done, "output": self.digests[name], "inputs": inputs})
            return h
        why = ""
        if exists and changed:
            why = f"; the output of {', '.join(changed)} changed since this stage read it"
        elif recalibrated_by_hand:
            why = "; its calibration was changed after this stage wrote it"
        step, action = fn, "run"
        interrupted = (done.get("running") and done.get("hash") == h and done.get("inputs") == inputs
                       and (output.parent / "state.json").exists())
        if resume is not None and interrupted and not self.cfg.force:
            step, action = resume, "resume"
            why += "; continuing its interrupted run from the last evaluation (the same weights as an uninterrupted one)"
        elif (exists and recalibrate is not None and not changed
                and self.made_by_recalibratable(output.parent, cfg, deps, done, recalibrate[0])):
            step, action = recalibrate[1], "recal"
            why += "; only its calibration differs from this config's, the trained weights are kept"
            # kept while recalibrating, so that an interrupted recalibration redoes itself (config.json is written
            # atomically), but without the output's digest, which the recalibration is about to change
            write_json(marker, {k: v for k, v in done.items() if k != "output"})
        else:  # until it finishes, the marker says that this stage (this hash, these inputs) is being made
            marker.parent.mkdir(parents=True, exist_ok=True)
            write_json(marker, {"hash": h, "stage": name, "inputs": inputs, "running": True})
        t = time.perf_counter()
        self.log(f"{'[' + action + ']':<9}{name} ({h}) seed={self.cfg.seed}{why}")
        step()
        wall = time.perf_counter() - t
        # A recalibrated stage keeps its training's wall time, which the report sums as training time.
        self.stage_wall[name] = float(done.get("wall_s", 0.0)) if action == "recal" else wall
        self.hashes[name], self.digests[name] = h, output_digest(output)
        made = {"hash": h, "stage": name, "wall_s": self.stage_wall[name], "output": self.digests[name], "inputs": inputs}
        if recalibrate is not None:  # the calibration fields this hash was made with, for made_by_recalibratable
            made["calibration_fields"] = {f: getattr(cfg, f) for f in recalibrate[0]}
        write_json(marker, made)
        self.log(f"[done]   {name} in {wall:.1f} s")
        return h

    def require_unchanged(self, name: str, output: Path, done: dict[str, Any], now: str) -> bool:
        """Refuse to go on when ``output``'s contents (digest ``now``) are no longer what this stage wrote; say
        whether its calibration alone changed (`b2m calibrate` by hand: recomputable in seconds from the weights, so
        it is redone, not refused).

        For any other change, running the stage again would overwrite the file and skipping it would report
        results that this pipeline did not make; which of the two the user wants only they can say. A marker
        from before digests is trusted.
        """
        was = done.get("output")
        if was is None or was == now:
            return False
        if was.split(":")[0] == now.split(":")[0]:
            return True
        raise RunError(f"{output}: its contents changed after `b2m reproduce` wrote it (stage {name!r}; retrained or "
                       f"edited by hand?). Move your file out of {self.out} to keep it, then delete "
                       f"{output.with_name(output.name + '.stage.json')} to have this stage made again, or rerun "
                       "with --force to remake every stage.")

    def stage_hash(self, cfg: Any, deps: tuple[str, ...]) -> str:
        body = json.dumps({"config": self.portable(cfg), "deps": [self.hashes[d] for d in deps],
                           "version": b2m.__version__}, sort_keys=True, default=str)
        return hashlib.sha256(body.encode()).hexdigest()[:16]

    def made_by_recalibratable(self, run: Path, cfg: Any, deps: tuple[str, ...], done: dict[str, Any],
                               fields: tuple[str, ...]) -> bool:
        """Whether the marker ``done``'s hash is that of ``cfg`` with ``fields`` as they were when the stage ran.

        The marker records them; an older marker is judged by the run folder's config.json.
        """
        if done.get("hash") == self.stage_hash(cfg, deps):  # made by cfg itself (its calibration since changed by hand)
            return True
        try:
            was = done.get("calibration_fields") or json.loads((run / "config.json").read_text()).get("train", {})
            # a field added since the run was made had, by then, the value that keeps it out of the hash
            was = {name: v for (kind, name), v in HASH_NEUTRAL.items() if kind == type(cfg).__name__} | was
            return "hash" in done and done["hash"] == self.stage_hash(replace(cfg, **{f: was[f] for f in fields}), deps)
        except (OSError, ValueError, KeyError, TypeError):  # no such run, or one from before those fields
            return False

    def portable(self, cfg: Any) -> dict[str, Any]:
        """``cfg`` as hashed: paths inside the output folder relative to it, and no worker count.

        So a results folder that is moved, copied or spelt differently (``results`` against
        ``./results``) keeps its finished stages, and so does a rerun with other ``--workers``
        (which never changes an evaluation's results; a test checks it).
        """
        root = self.out.resolve()

        def rel(p: Path) -> str:
            try:
                return "<out>/" + p.resolve().relative_to(root).as_posix()
            except ValueError:  # outside the output folder: kept as given
                return str(p)

        d = C.to_json_dict(cfg, path=rel)
        d.pop("workers", None)
        for (kind, name), neutral in HASH_NEUTRAL.items():
            *parents, leaf = name.split(".")
            sub = d
            for k in parents:
                sub = sub.get(k) if isinstance(sub, dict) else None
            if type(cfg).__name__ == kind and isinstance(sub, dict) and sub.get(leaf, object()) == neutral:
                sub.pop(leaf)
        tags = [tag for kind, applies, tag in REVISIONS if type(cfg).__name__ == kind and applies(d)]
        if tags:
            d["revisions"] = tags
        return d

    # ------------------------------------------------------------------ stages
    def collect(self) -> None:
        from b2m.data.collect import collect_demos, collect_explore

        p, s, d = self.p, self.cfg.seed, self.out / "data"
        ex = C.CollectExploreConfig(episodes=p.explore_episodes, steps_per_episode=p.explore_steps, seed=s,
                                    out=d / "explore.hdf5", overwrite=True)
        self.stage("collect explore", ex.out, ex, lambda: collect_explore(ex))
        for task, n in (("pick-and-drop", p.pick_demos), ("push", p.push_demos)):
            c = C.CollectDemosConfig(task=task, episodes=n, seed=s, out=d / f"{task}.hdf5", overwrite=True)
            self.stage(f"collect {task}", c.out, c, lambda c=c: collect_demos(c))
            if options := self.bc_data_options(task):
                stage, path = self.bc_data(task)
                c = replace(c, out=path, **options)
                self.stage(stage, c.out, c, lambda c=c: collect_demos(c))

    def bc_data_options(self, task: str) -> dict[str, float]:
        """The `CollectDemosConfig` fields that the preset sets for the demonstrations BC trains on ({}: the task's own)."""
        o = {"inject_noise": self.p.bc_inject_noise} if self.p.bc_inject_noise else {}
        if self.p.bc_via_radius and task == "pick-and-drop":
            o["via_radius"] = self.p.bc_via_radius
        return o

    def bc_data(self, task: str) -> tuple[str, Path]:
        """(stage, file) of the demonstrations BC trains on: the task's own, or the preset's variant of them."""
        o = self.bc_data_options(task)
        if not o:
            return f"collect {task}", self.out / "data" / f"{task}.hdf5"
        short = {"inject_noise": "inject", "via_radius": "via"}
        tag = "-".join(f"{short[k]}{100 * v:g}cm" for k, v in o.items())  # inject_noise 0.01 -> inject1cm
        return f"collect {task} {tag}", self.out / "data" / f"{task}-{tag}.hdf5"

    def train(self) -> None:
        from b2m.train import density, encoder, policy

        p, s, r, d = self.p, self.cfg.seed, self.out / "runs", self.out / "data"
        common = dict(batch_size=p.batch_size, eval_every=p.eval_every, seed=s, overwrite=True)
        enc = C.TrainEncoderConfig(data=d / "explore.hdf5", out=r / "encoder", steps=p.encoder_steps,
                                   channels=p.encoder_channels,
                                   diagnose_data=(d / "pick-and-drop.hdf5", d / "push.hdf5"), **common)
        self.stage("train encoder", enc.out / "model.safetensors", enc, lambda: encoder.run(enc),
                   ("collect explore", "collect pick-and-drop", "collect push"), resume=lambda: encoder.run(resumed(enc)))
        # Only the quantiles the user set: left at None they stay out of the configs as given, and so of the hashes.
        close_q = {} if self.cfg.gripper_quantile is None else {"gripper_quantile": self.cfg.gripper_quantile}
        eps_q = {} if self.cfg.calibration_quantile is None else {"calibration_quantile": self.cfg.calibration_quantile}
        for task in ("pick-and-drop", "push"):
            shifts = (0, 1) if task == "pick-and-drop" else (0,)
            data_stage, data = self.bc_data(task)  # both BCs of a task read the same demonstrations
            for k in shifts:
                name = f"bc-{task}" + ("-shift1" if k else "")
                pc = C.TrainPolicyConfig(data=data, out=r / name, steps=p.policy_steps, shift_actions=k,
                                         backbone=p.policy_backbone, precision=p.policy_precision, **close_q, **common)
                again = C.CalibratePolicyConfig(run=pc.out, data=pc.data,
                                                **{f: getattr(pc, f) for f in C.GRIPPER_QUANTILES})
                self.stage(f"train {name}", pc.out / "model.safetensors", pc, lambda pc=pc: policy.run(pc),
                           (data_stage,),
                           (C.GRIPPER_QUANTILES, lambda c=again: policy.recalibrate(c)),
                           resume=lambda pc=pc: policy.run(resumed(pc)))
            members = []
            for k in range(p.density_seeds):
                name = f"density-{task}" + (f"-seed{k}" if k else "")
                dc = C.TrainDensityConfig(data=d / f"{task}.hdf5", encoder=r / "encoder", out=r / name,
                                          steps=p.density_steps, hidden=p.density_hidden, **eps_q,
                                          **{**common, "seed": s + k})
                again_d = C.CalibrateDensityConfig(run=dc.out, data=dc.data, encoder=dc.encoder,
                                                   quantile=dc.calibration_quantile)
                self.stage(f"train {name}", dc.out / "model.safetensors", dc, lambda dc=dc: density.run(dc),
                           (f"collect {task}", "train encoder"),
                           (("calibration_quantile",), lambda c=again_d: density.recalibrate(c)),
                           resume=lambda dc=dc: density.run(resumed(dc)))
                members.append(name)
            if len(members) > 1:
                ec = C.EnsembleDensityConfig(members=tuple(r / m for m in members), data=d / f"{task}.hdf5",
                                             encoder=r / "encoder", out=self.density_run(task), keep=p.density_keep,
                                             overwrite=True, **eps_q)
                self.stage(self.density_stage(task), ec.out / "model.safetensors", ec,
                           lambda ec=ec: density.run_ensemble(ec), tuple(f"train {m}" for m in members))

    def diagnose(self) -> dict[str, dict[str, Any]]:
        """`b2m diagnose density` of each task's density, into <out>/diagnostics/density-<task>/."""
        from b2m.evaluate import density_diagnostics

        out = {}
        for task in ("pick-and-drop", "push"):
            dd = C.DiagnoseDensityConfig(run=self.density_run(task), data=self.out / "data" / f"{task}.hdf5",
                                         encoder=self.out / "runs" / "encoder", probes=self.p.density_probes,
                                         seed=self.cfg.seed, out=self.out / "diagnostics" / f"density-{task}")
            self.stage(f"diagnose density-{task}", dd.out / "diagnostics.json", dd,
                       lambda dd=dd: density_diagnostics.run(dd), (self.density_stage(task),))
            out[task] = json.loads((dd.out / "diagnostics.json").read_text())
        return out

    def density_run(self, task: str) -> Path:
        """The density BC+R uses: the trained one, or the ensemble of the preset's density seeds."""
        return self.out / "runs" / (f"density-{task}" + ("-ensemble" if self.p.density_seeds > 1 else ""))

    def density_stage(self, task: str) -> str:
        return f"ensemble density-{task}" if self.p.density_seeds > 1 else f"train density-{task}"

    def methods(self) -> tuple[str, ...]:
        """The policies of every row: BC, BC+R (the preset's blend), one BC+R per extra row."""
        return ("BC", "BC+R", *(f"BC+R {r}" for r in self.p.extra_rows))

    @staticmethod
    def slug(method: str) -> str:
        return method.replace("+", "p").replace(" ", "-")  # BC+R tangent -> BCpR-tangent

    def variant_of(self, method: str) -> dict[str, Any]:
        """The `b2m eval` settings of a BC+R row: the preset's blend, or an extra row's."""
        return EXTRA_ROWS[method.split(" ", 1)[1]][0] if " " in method else {"blend": self.p.blend}

    def cells(self) -> list[tuple[str, str, str, str]]:
        """(task, row, method, condition) for every evaluated cell."""
        out = []
        for cond in ("nominal", "perturbed"):
            for m in (*self.methods(), "expert"):
                out.append(("pick-and-drop", cond, m, cond))
            for m in self.methods():
                out.append(("pick-and-drop", f"shifted-{cond}", m, cond))
        for m in (*self.methods(), "expert"):
            out.append(("push", "nominal", m, "nominal"))
        return out

    def eval_cfg(self, task: str, row: str, method: str, cond: str, record: int = 0) -> C.EvalConfig:
        r = self.out / "runs"
        bc = r / (f"bc-{task}" + ("-shift1" if row.startswith("shifted") else ""))
        kw: dict[str, Any] = dict(task=task, condition=cond, episodes=self.p.eval_episodes, seed=self.cfg.seed,
                                  workers=self.cfg.workers, record=record,
                                  out=self.out / "evals" / f"{task}-{row}-{self.slug(method)}.json")
        if method == "expert":
            return C.EvalConfig(expert=True, **kw)
        if method.startswith("BC+R"):
            kw.update(encoder=r / "encoder", density=self.density_run(task), **self.variant_of(method))
        if cond == "perturbed":  # also report the rates over the seeds this policy solved nominally
            kw["solved_by"] = self.out / "evals" / f"{task}-{row.replace('perturbed', 'nominal')}-BC.json"
        return C.EvalConfig(policy=bc, **kw)

    def evaluate(self) -> dict[str, dict]:
        from b2m.evaluate.rollout import EvalPool

        with EvalPool(self.cfg.workers) as pool:  # one set of workers for every cell, not one per cell
            return self._evaluate(pool)

    def _evaluate(self, pool) -> dict[str, dict]:
        from b2m.data import open_dataset
        from b2m.evaluate.offmanifold import manifold_points
        from b2m.evaluate.rollout import evaluate

        manifolds = {}
        for task in ("pick-and-drop", "push"):
            with open_dataset(self.out / "data" / f"{task}.hdf5") as ds:
                manifolds[task] = manifold_points(ds)
        results, self.recorded = {}, {}
        for task, row, method, cond in self.cells():
            rec = self.p.videos if (cond == "perturbed" and method in ("BC", "BC+R")) else 0  # the videos' two rows
            ec = self.eval_cfg(task, row, method, cond, record=rec)
            bc = f"train bc-{task}" + ("-shift1" if row.startswith("shifted") else "")
            # What each row's rollouts read: BC alone never runs the encoder or the density, so it is not
            # re-evaluated when only they change (a new eps, say); the demonstrator reads none of the runs.
            deps = {"expert": (), "BC": (bc, f"collect {task}")}.get(
                method, ("train encoder", self.density_stage(task), bc, f"collect {task}"))
            holder: dict[str, Any] = {}

            def go(ec=ec, holder=holder, task=task):
                holder["summary"], holder["records"] = evaluate(ec, manifolds[task], pool)

            self.stage(f"eval {task} {row} {method}", ec.out, ec, go, deps)
            results[(task, row, method)] = json.loads(ec.out.read_text())
            if "records" in holder:
                self.recorded[(task, row, method)] = [r for r in holder["records"] if "frames" in r]
        return results

    # ------------------------------------------------------------------ reporting
    def figures(self, results) -> dict[str, str]:
        import shutil

        from b2m.data import open_dataset
        from b2m.viz import plots

        figs: dict[str, str] = {}
        copies = [("latent_map", self.out / "runs" / "encoder" / "latent_map.png", "latent_map.png")]
        copies += [(f"log_rho_{t}", self.out / "diagnostics" / f"density-{t}" / "log_rho.png", f"log_rho-{t}.png")
                   for t in ("pick-and-drop", "push")]
        for key, src, name in copies:
            if src.exists():
                tmp = self.out / "plots" / f".{name}.tmp"
                shutil.copy(src, tmp)
                tmp.replace(self.out / "plots" / name)
                figs[key] = f"plots/{name}"
        r = self.out / "runs"
        rec = b2m.load_recovery(r / "encoder", self.density_run("pick-and-drop"))
        with open_dataset(self.out / "data" / "pick-and-drop.hdf5") as ds:
            figs["density_slice"] = str(plots.demo_density_slice(rec, ds, self.out / "plots" / "density_slice.png")
                                        .relative_to(self.out))
        rows = []
        for (task, row, method), s in results.items():
            for metric, v in s["rates"].items():
                if metric == "grasp":
                    continue
                rows.append({"label": f"{task[:4]} {row} {metric} {method}", **v})
        figs["success_bars"] = str(plots.success_bars(rows, self.out / "plots" / "success.png").relative_to(self.out))
        for row in ("perturbed", "shifted-perturbed"):
            bc_eps = self._recorded("pick-and-drop", row, "BC", rec)
            bcr_eps = self._recorded("pick-and-drop", row, "BC+R", rec)
            if bc_eps and bcr_eps:
                figs[f"traces_{row}"] = str(plots.traces(bc_eps, bcr_eps, self.out / "plots" / f"traces-{row}.png")
                                            .relative_to(self.out))
                for j, (a, b) in enumerate(zip(bc_eps, bcr_eps)):
                    v = plots.side_by_side_video(a, b, self.out / "videos" / f"{row}-{j}-bc-vs-bcr.gif")
                    figs[f"video_{row}_{j}"] = str(v.relative_to(self.out))
        return figs

    def _recorded(self, task: str, row: str, method: str, rec) -> list[dict]:
        """Recorded episodes of a cell, re-run from their seeds if the cell came from cache."""
        eps = self.recorded.get((task, row, method))
        if eps is None and not self.p.videos:  # a preset without videos records none, from cache or not
            return []
        if eps is None:
            from b2m.evaluate.rollout import run_episodes

            ec = replace(self.eval_cfg(task, row, method, "perturbed", record=self.p.videos),
                         episodes=self.p.videos, workers=1)
            from b2m.data import open_dataset
            from b2m.evaluate.offmanifold import manifold_points

            with open_dataset(self.out / "data" / f"{task}.hdf5") as ds:
                eps = run_episodes(ec, manifold_points(ds))
        if method == "BC":  # BC has no gate; score its frames with the same encoder and density
            from b2m.evaluate.rollout import score_recorded

            score_recorded(rec, eps)
        return eps

    def report(self, results, figs, wall: float, density_diag: dict[str, dict[str, Any]]) -> None:
        from b2m.report import write_report

        diag = json.loads((self.out / "runs" / "encoder" / "diagnostics.json").read_text())
        tasks = ("pick-and-drop", "push")
        metrics = {t: json.loads((self.density_run(t) / "metrics.json").read_text()) for t in tasks}
        dens = {t: m["best_valid"] if "best_valid" in m else m["valid_nll"] for t, m in metrics.items()}  # ensemble: valid_nll
        calib = {t: json.loads((self.density_run(t) / "config.json").read_text())["calibration"] for t in tasks}
        from b2m.train.density import run_o0_gain

        o0 = {t: run_o0_gain(self.density_run(t), self.out / "runs" / "encoder", self.out / "data" / f"{t}.hdf5")
              ["o0_gain_nats_median"] for t in tasks}
        notes = [self.p.caveat] if self.p.caveat else []
        if self.p.density_seeds > 1 or self.p.blend != "linear":
            seeds = (f"the best {self.p.density_keep} of {self.p.density_seeds} density seeds by valid NLL"
                     if self.p.density_keep else f"{self.p.density_seeds} density seeds")
            notes.append(f"**BC+R here is b2m's variant, not the paper's:** the density is the mean of "
                         f"{seeds} (`b2m ensemble`) and the blend is `{self.p.blend}`; the "
                         "paper's BC+R has one density and the linear blend (preset `paper`).")
        else:
            notes.append("BC+R is the paper's method (pi_R and the gate in the authors' code's forms): one density "
                         "and the linear blend `rho_bar * pi + (1 - rho_bar) * pi_R` (`b2m eval --blend linear`).")
        notes.append(f"The density's FC after its o_0 trunk has {self.p.density_hidden} units "
                     f"(`b2m train density --hidden {self.p.density_hidden}`): "
                     + ("the paper's network." if self.p.density_hidden == 16 else
                        "**b2m's variant, not the paper's network**, which has 16."))
        for r in self.p.extra_rows:
            notes.append(f"BC+R {r} is the same BC, encoder and density with {EXTRA_ROWS[r][1]}.")
        if self.p.bc_inject_noise:
            notes.append(f"**BC here is b2m's variant, not the paper's:** every BC trained on demonstrations "
                         f"collected with {100 * self.p.bc_inject_noise:g} cm of noise injected into each step (DART, "
                         f"`b2m collect demos --inject-noise {self.p.bc_inject_noise:g}`, `{self.bc_data('pick-and-drop')[1].name}`);"
                         " the density and the demonstrator row use the clean demonstrations, as in preset `paper`.")
        if self.p.bc_via_radius:
            notes.append(f"**The pick-and-drop BCs here are b2m's variant, not the paper's:** they trained on "
                         f"demonstrations that come in to the cylinder from a random side, through a point "
                         f"{100 * self.p.bc_via_radius:g} cm from it (`b2m collect demos --via-radius "
                         f"{self.p.bc_via_radius:g}`, `{self.bc_data('pick-and-drop')[1].name}`); the density, the "
                         "demonstrator row and push use the paper's demonstrations, as in preset `paper`.")
        note = " ".join(notes)
        write_report(self.out, self.cfg, results, PAPER, diag, dens, calib, figs, wall, self.stage_wall, note, o0,
                     density_diag)


def run(cfg: C.ReproduceConfig) -> None:
    import torch

    t0 = time.perf_counter()
    pl = Pipeline(cfg)
    pl.log(f"b2m {b2m.__version__} reproduce --preset {cfg.preset} --seed {cfg.seed} --workers {cfg.workers}; "
           f"python {platform.python_version()}, torch {torch.__version__}, numpy {np.__version__}, "
           f"mujoco {__import__('mujoco').__version__}")
    pl.collect()
    pl.train()
    density_diag = pl.diagnose()
    results = pl.evaluate()
    figs = pl.figures(results)
    wall = time.perf_counter() - t0
    pl.report(results, figs, wall, density_diag)
    pl.log(f"wrote {pl.out / 'results.md'} and {pl.out / 'results.json'} in {wall:.0f} s")
