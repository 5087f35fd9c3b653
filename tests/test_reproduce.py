import json
import re

import pytest

from b2m.cli import main


def test_reproduce_smoke_end_to_end(tmp_path):
    out = tmp_path / "results"
    assert main(["reproduce", "--preset", "smoke", "--out", str(out)]) == 0
    md = (out / "results.md").read_text()
    # Tables parse: every row of Table I has 7 cells, and every cell with a rate has an interval.
    rows = [line for line in md.splitlines() if line.startswith("| ") and "%" in line]
    assert len(rows) >= 28  # 13 cells of the paper's tables + 5 each of BC+R tangent, persist and debounced
    for line in rows:
        for cell in line.strip("|").split("|"):
            m = re.fullmatch(r"\s*(\d+)% \[(\d+), (\d+)\]\s*", cell)
            if m:
                rate, lo, hi = map(int, m.groups())
                assert lo <= rate <= hi
    res = json.loads((out / "results.json").read_text())
    assert len(res["cells"]) == 28 and res["encoder"]["datasets"]
    # how much each density reads o_0, as its training measured it
    assert res["density_o0_gain_nats"] == {t: json.loads((out / "runs" / f"density-{t}" / "metrics.json").read_text())
                                           ["o0"]["o0_gain_nats_median"] for t in ("pick-and-drop", "push")}
    assert "reads o_0" in md
    # `b2m diagnose density` of both densities, on the preset's probe counts
    for t in ("pick-and-drop", "push"):
        dd = res["density_diagnostics"][t]
        assert dd["ood"]["pairs"] == 4 and dd["recovery_alone"]["starts"] == 2
        assert dd["o0"]["o0_gain_nats_median"] == res["density_o0_gain_nats"][t]
        assert (out / "diagnostics" / f"density-{t}" / "diagnostics.json").stat().st_size > 0
    assert "OOD AUROC, 5-15 cm off" in md and "first-FC units that fire" in md
    for row in ("BC+R tangent", "BC+R persist", "BC+R debounced"):
        assert len([c for c in res["cells"] if c["method"] == row]) == 5 and row in md
    assert "paper's method" in md and "`b2m eval --gate-persist 3`" in md
    assert "too small to show the method's effect" in md.split("## Table I")[0]  # said before the tables
    persist = json.loads((out / "evals" / "pick-and-drop-perturbed-BCpR-persist.json").read_text())["config"]
    assert persist["gate_persist"] == 3 and persist["blend"] == "linear"
    deb = json.loads((out / "evals" / "push-nominal-BCpR-debounced.json").read_text())["config"]
    assert (deb["blend"], deb["gate_persist"], deb["gate_release"]) == ("tangent", 3, 3)
    for rel in res["figures"].values():
        assert (out / rel).stat().st_size > 0
    assert {"latent_map", "density_slice", "success_bars", "traces_perturbed", "log_rho_pick-and-drop",
            "log_rho_push"} <= set(res["figures"])
    assert any(k.startswith("video_") for k in res["figures"])
    log = (out / "run.log").read_text()
    assert "torch" in log and "seed=0" in log
    # A rerun skips every finished stage, also after the folder is moved and with other --workers.
    moved = out.rename(tmp_path / "moved")
    assert main(["reproduce", "--preset", "smoke", "--out", str(moved), "--workers", "1"]) == 0
    log2 = (moved / "run.log").read_text()[len(log):]
    assert "[run]" not in log2 and log2.count("[cached]") >= 20
    assert json.loads((moved / "results.json").read_text())["cells"] == res["cells"]
    # Another eps quantile recalibrates the trained densities instead of retraining them, keeps BC's cells, which
    # never read the density, and re-evaluates BC+R's.
    weights = {t: (moved / "runs" / f"density-{t}" / "model.safetensors").read_bytes() for t in ("pick-and-drop", "push")}
    assert main(["reproduce", "--preset", "smoke", "--out", str(moved), "--calibration-quantile", "0.3"]) == 0
    log3 = (moved / "run.log").read_text()[len(log) + len(log2):]
    assert "[run]    train" not in log3 and log3.count("[recal]  train density") == 2
    assert re.search(r"\[cached\] eval pick-and-drop nominal BC \(", log3)
    assert re.search(r"\[run\]    eval pick-and-drop nominal BC\+R \(", log3)
    for t, w in weights.items():
        run = json.loads((moved / "runs" / f"density-{t}" / "config.json").read_text())
        assert run["calibration"]["quantile"] == run["train"]["calibration_quantile"] == 0.3
        assert (moved / "runs" / f"density-{t}" / "model.safetensors").read_bytes() == w
    assert main(["reproduce", "--preset", "smoke", "--out", str(moved), "--calibration-quantile", "0.3"]) == 0
    assert "[run]" not in (moved / "run.log").read_text()[len(log) + len(log2) + len(log3):]


def test_reproduce_with_a_density_ensemble_and_the_tangent_blend(tmp_path, monkeypatch):
    from dataclasses import replace

    from b2m.evaluate import reproduce

    # the smoke preset with paper-ensemble's method: the best 2 of 3 density seeds averaged, tangent blend
    monkeypatch.setitem(reproduce.PRESETS, "smoke", replace(reproduce.PRESETS["smoke"], density_seeds=3, density_keep=2,
                                                           blend="tangent", extra_rows=(), videos=0))
    out = tmp_path / "results"
    assert main(["reproduce", "--preset", "smoke", "--out", str(out)]) == 0
    for task in ("pick-and-drop", "push"):
        ens = json.loads((out / "runs" / f"density-{task}-ensemble" / "config.json").read_text())
        assert ens["arch"] == "density-ensemble" and ens["model"]["members"] == 2
        assert (out / "runs" / f"density-{task}-seed2" / "model.safetensors").exists()
        m = json.loads((out / "runs" / f"density-{task}-ensemble" / "metrics.json").read_text())
        assert len(m["members"]) == 2 and m["member_valid_nll"] == sorted(m["member_valid_nll"])  # best first
        bcr = json.loads((out / "evals" / f"{task}-nominal-BCpR.json").read_text())["config"]
        assert bcr["blend"] == "tangent" and bcr["density"].endswith(f"density-{task}-ensemble")
    assert "b2m's variant, not the paper's" in (out / "results.md").read_text()
    assert "the best 2 of 3 density seeds by valid NLL" in (out / "results.md").read_text()


@pytest.mark.parametrize("field, value, key, tag, tasks", [
    ("bc_inject_noise", 0.01, "inject_noise", "inject1cm", ("pick-and-drop", "push")),  # paper-dart's BC data
    ("bc_via_radius", 0.06, "via_radius", "via6cm", ("pick-and-drop",)),  # paper-via's: push keeps its own
])
def test_reproduce_with_bcs_on_their_own_demonstrations(tmp_path, monkeypatch, field, value, key, tag, tasks):
    from dataclasses import replace

    from b2m.data import open_dataset
    from b2m.evaluate import reproduce

    # the smoke preset with that preset's BC data: BCs on the variant demonstrations, the density on the paper's
    monkeypatch.setitem(reproduce.PRESETS, "smoke", replace(reproduce.PRESETS["smoke"], extra_rows=(), videos=0,
                                                           **{field: value}))
    out = tmp_path / "results"
    assert main(["reproduce", "--preset", "smoke", "--out", str(out)]) == 0
    for task in ("pick-and-drop", "push"):
        own = out / "data" / f"{task}-{tag}.hdf5"
        assert own.exists() == (task in tasks)
        if task in tasks:
            with open_dataset(own) as ds:
                assert ds.env_args[key] == value
        with open_dataset(out / "data" / f"{task}.hdf5") as ds:
            assert key not in ds.env_args
        bc_data = own if task in tasks else out / "data" / f"{task}.hdf5"
        bcs = ("bc-pick-and-drop", "bc-pick-and-drop-shift1") if task == "pick-and-drop" else ("bc-push",)
        for bc in bcs:
            assert json.loads((out / "runs" / bc / "config.json").read_text())["train"]["data"] == str(bc_data)
        density = json.loads((out / "runs" / f"density-{task}" / "config.json").read_text())["train"]["data"]
        assert density == str(out / "data" / f"{task}.hdf5")
    assert f"pick-and-drop-{tag}.hdf5" in (out / "results.md").read_text()
    log = (out / "run.log").read_text()
    assert main(["reproduce", "--preset", "smoke", "--out", str(out)]) == 0
    assert "[run]" not in (out / "run.log").read_text()[len(log):]


def test_the_config_accepts_exactly_the_presets_that_exist():
    import pytest

    from b2m import config as C
    from b2m.evaluate.reproduce import PAPER_PRESET, PRESETS

    assert set(PRESETS) == set(C.PRESET_NAMES)
    for name in PRESETS:
        assert C.ReproduceConfig(preset=name).preset == name
    with pytest.raises(ValueError, match="paper-dart"):  # an unknown name lists the ones that exist
        C.ReproduceConfig(preset="paper-dar")
    # the paper-sized presets differ from `paper` only where they say
    assert PRESETS["paper-dart"].bc_inject_noise == 0.01 and PAPER_PRESET.bc_inject_noise == 0.0
    assert PRESETS["paper-resnet18"].explore_steps == PAPER_PRESET.explore_steps == 800
    assert PRESETS["paper-hidden64"].density_hidden == 64 and PAPER_PRESET.density_hidden == 16


def test_a_field_added_at_its_neutral_value_keeps_the_stage_hash(tmp_path):
    from b2m import config as C
    from b2m.evaluate.reproduce import HASH_NEUTRAL, Pipeline

    pl = Pipeline(C.ReproduceConfig(out=tmp_path / "r", preset="smoke"))
    assert ("TrainEncoderConfig", "augment_shift") in HASH_NEUTRAL
    assert "augment_shift" not in pl.portable(C.TrainEncoderConfig())  # as the hash was before the field existed
    assert pl.portable(C.TrainEncoderConfig(augment_shift=2))["augment_shift"] == 2
    assert pl.portable(C.TrainPolicyConfig(augment_shift=0))["augment_shift"] == 0  # only the listed config's field


def test_a_nested_field_at_its_neutral_value_keeps_the_stage_hash(tmp_path):
    from b2m import config as C
    from b2m.evaluate.reproduce import Pipeline

    pl = Pipeline(C.ReproduceConfig(out=tmp_path / "r", preset="smoke"))
    p = pl.portable(C.EvalConfig(expert=True, condition="perturbed"))["perturbation"]
    assert "trigger" not in p and "gripper" not in p and p["push_steps"] == 35
    moved = C.EvalConfig(expert=True, condition="perturbed", perturbation=C.PerturbationConfig(trigger="grasp", gripper="hold"))
    assert {"trigger": "grasp", "gripper": "hold"}.items() <= pl.portable(moved)["perturbation"].items()


def test_a_stage_that_differs_only_in_calibration_is_recalibrated_not_retrained(tmp_path):
    from dataclasses import replace

    from b2m import config as C
    from b2m.evaluate.reproduce import Pipeline

    pl = Pipeline(C.ReproduceConfig(out=tmp_path / "r", preset="smoke"))
    run = tmp_path / "r" / "runs" / "den"
    calls: list[str] = []

    def train(cfg):
        def fn():
            run.mkdir(parents=True, exist_ok=True)
            (run / "model.safetensors").write_bytes(b"w")
            (run / "config.json").write_text(json.dumps({"train": C.to_json_dict(cfg)}))
            calls.append("train")
        return fn

    def stage(cfg):
        recal = (("calibration_quantile",), lambda: calls.append("recal"))
        pl.stage("train den", run / "model.safetensors", cfg, train(cfg), (), recal)

    first = C.TrainDensityConfig(out=run, calibration_quantile=0.05)
    stage(first)
    stage(replace(first, calibration_quantile=0.02))  # only the quantile: recalibrated
    stage(replace(first, calibration_quantile=0.02))  # and then cached
    assert calls == ["train", "recal"]
    stage(replace(first, calibration_quantile=0.02, steps=10))  # a field that changes the weights: retrained
    assert calls == ["train", "recal", "train"]
    # Judged by the fields the marker records, else by what the run folder says trained it: a run from before the
    # field exists is retrained.
    (run / "config.json").write_text(json.dumps({"train": {}}))
    other, fields = replace(first, calibration_quantile=0.02), ("calibration_quantile",)
    assert not pl.made_by_recalibratable(run, other, (), {"hash": pl.stage_hash(first, ())}, fields)
    assert pl.made_by_recalibratable(run, other, (), {"hash": pl.stage_hash(first, ()),
                                                      "calibration_fields": {"calibration_quantile": 0.05}}, fields)
    # A calibration field added since the marker was written counts as its hash-neutral value (what runs made
    # before it did), so setting it recalibrates an older run instead of retraining it.
    policy = C.TrainPolicyConfig(out=run, release_open_quantile=0.0)
    fields = C.GRIPPER_QUANTILES
    older = {"hash": pl.stage_hash(policy, ()), "calibration_fields": {"gripper_quantile": 0.1, "release_quantile": 0.02}}
    assert pl.made_by_recalibratable(run, replace(policy, release_open_quantile=0.75), (), older, fields)


def test_a_stage_reruns_when_its_input_was_remade_and_refuses_an_output_changed_by_hand(tmp_path):
    import pytest

    from b2m import config as C
    from b2m.evaluate.reproduce import Pipeline
    from b2m.models.checkpoint import RunError

    pl = Pipeline(C.ReproduceConfig(out=tmp_path / "r", preset="smoke"))
    data, run = tmp_path / "r" / "data" / "d.hdf5", tmp_path / "r" / "runs" / "den"
    calls: list[str] = []
    content = {"data": b"episodes", "weights": b"w", "eps": 1.0}
    up, down = C.CollectExploreConfig(out=data), C.TrainDensityConfig(out=run, calibration_quantile=0.05)

    def collect():
        data.write_bytes(content["data"])
        calls.append("collect")

    def train():
        run.mkdir(parents=True, exist_ok=True)
        (run / "model.safetensors").write_bytes(content["weights"])
        (run / "config.json").write_text(json.dumps({"train": C.to_json_dict(down),
                                                     "calibration": {"eps_log": content["eps"]}}))
        calls.append("train")

    def both():
        pl.stage("collect d", data, up, collect)
        pl.stage("train den", run / "model.safetensors", down, train, ("collect d",),
                 (("calibration_quantile",), lambda: calls.append("recal")))

    both()
    both()
    assert calls == ["collect", "train"]
    # A marker from before digests is trusted, and gets them.
    marker = run / "model.safetensors.stage.json"
    old = json.loads(marker.read_text())
    marker.write_text(json.dumps({k: old[k] for k in ("hash", "stage", "wall_s")}))
    both()
    assert calls == ["collect", "train"]
    assert json.loads(marker.read_text()) == {k: v for k, v in old.items() if k != "calibration_fields"}
    # The data remade with other contents (its marker gone, another CPU, ...): the run that read it is retrained,
    # not recalibrated, although its config is unchanged.
    (data.parent / "d.hdf5.stage.json").unlink()
    content["data"] = b"other episodes"
    both()
    assert calls == ["collect", "train", "collect", "train"]
    log = (tmp_path / "r" / "run.log").read_text()
    assert re.search(r"\[run\]    train den \(\w+\) seed=0; the output of collect d changed since", log)
    # An output changed by hand is neither overwritten nor reported: refused, with the way out.
    data.write_bytes(b"edited")
    with pytest.raises(RunError, match="its contents changed after `b2m reproduce` wrote it"):
        both()
    assert data.read_bytes() == b"edited"
    data.write_bytes(b"other episodes")
    # Its calibration alone changed by hand (`b2m calibrate density`): recomputable from the weights in seconds,
    # so the stage recalibrates, and the weights stay.
    cfg = json.loads((run / "config.json").read_text())
    cfg["calibration"]["eps_log"] = 2.0
    (run / "config.json").write_text(json.dumps(cfg))
    both()
    assert calls == ["collect", "train", "collect", "train", "recal"]
    assert "its calibration was changed after this stage wrote it" in (tmp_path / "r" / "run.log").read_text()
    both()
    assert calls[-1] == "recal" and len(calls) == 5
    # --force remakes it.
    Pipeline(C.ReproduceConfig(out=tmp_path / "r", preset="smoke", force=True)).stage(
        "collect d", data, up, collect)
    assert calls[-1] == "collect"


def test_a_behaviour_revision_changes_the_hash_of_the_stages_it_affects_only(tmp_path, monkeypatch):
    from dataclasses import replace

    from b2m import config as C
    from b2m.evaluate import reproduce

    pl = reproduce.Pipeline(C.ReproduceConfig(out=tmp_path / "r", preset="smoke"))
    plain = C.EvalConfig(policy=tmp_path / "bc", out=tmp_path / "r" / "evals" / "x.json")
    persist = replace(plain, gate_persist=3)
    assert "revisions" not in pl.portable(plain) and pl.portable(persist)["revisions"]
    before = {c: pl.stage_hash(c, ()) for c in (plain, persist)}
    monkeypatch.setattr(reproduce, "REVISIONS", [])
    assert pl.stage_hash(plain, ()) == before[plain] and pl.stage_hash(persist, ()) != before[persist]


def test_an_interrupted_training_stage_resumes_to_the_same_weights(tmp_path, tiny_demos, interrupt_bc):
    import pytest

    import b2m.train.policy as tp
    from b2m import config as C
    from b2m.evaluate.reproduce import Pipeline, resumed

    def train_stage(out):
        pl = Pipeline(C.ReproduceConfig(out=tmp_path / "r", preset="smoke"))
        pc = C.TrainPolicyConfig(data=tiny_demos, out=out, steps=8, eval_every=4, batch_size=8, overwrite=True)
        pl.stage("train bc", out / "model.safetensors", pc, lambda: tp.run(pc), resume=lambda: tp.run(resumed(pc)))

    train_stage(tmp_path / "r" / "runs" / "whole")
    interrupt_bc(6)  # Ctrl-C after the step-4 checkpoint
    cut = tmp_path / "r" / "runs" / "cut"
    with pytest.raises(KeyboardInterrupt):
        train_stage(cut)
    assert json.loads((cut / "model.safetensors.stage.json").read_text())["running"]
    interrupt_bc(None)
    train_stage(cut)
    log = (tmp_path / "r" / "run.log").read_text()
    assert "[resume] train bc" in log and "continuing its interrupted run" in log
    for f in ("last.safetensors", "model.safetensors"):
        assert (cut / f).read_bytes() == (tmp_path / "r" / "runs" / "whole" / f).read_bytes()
    assert "running" not in json.loads((cut / "model.safetensors.stage.json").read_text())
