import json
import math

import numpy as np
import pytest

from b2m.cli import main
from b2m.config import EvalConfig, PerturbationConfig
from b2m.envs import make_env
from b2m.evaluate.rollout import perturbation_action, wilson


def test_wilson_matches_known_values():
    # Textbook values (Wilson 1927; as statsmodels proportion_confint(method="wilson") gives).
    assert np.allclose(wilson(0, 10), (0.0, 0.27753), atol=1e-4)
    assert np.allclose(wilson(5, 10), (0.23659, 0.76341), atol=1e-4)
    assert np.allclose(wilson(10, 10), (0.72247, 1.0), atol=1e-4)


@pytest.mark.parametrize("theta", [0.0, 0.6, 1.4])
def test_perturbation_moves_gripper_as_configured(theta):
    p = PerturbationConfig(magnitude=0.08, push_steps=20, pause_steps=9)
    env = make_env("pick-and-drop")
    _, info = env.reset(seed=0)
    start = info["ee_pos"].copy()
    for t in range(p.push_steps + p.pause_steps):
        a = perturbation_action(p, theta, t)
        assert a is not None and a[3] == 0.0  # gripper open
        _, _, _, _, info = env.step(a)
    assert perturbation_action(p, theta, p.push_steps + p.pause_steps) is None  # policy back in control
    d = info["ee_pos"] - start
    assert np.allclose(d[:2], 0.08 * np.array([math.cos(theta), math.sin(theta)]), atol=0.006)
    assert abs(d[2]) < 0.005


@pytest.fixture(scope="module")
def trained(tmp_path_factory, tiny_demos, tiny_explore):
    root = tmp_path_factory.mktemp("evalruns")
    enc, bc, den = root / "enc", root / "bc", root / "den"
    main(["train", "encoder", "--data", str(tiny_explore), "--out", str(enc), "--steps", "10", "--eval-every", "10",
          "--batch-size", "8"])
    main(["train", "policy", "--data", str(tiny_demos), "--out", str(bc), "--steps", "10", "--eval-every", "10",
          "--batch-size", "8"])
    main(["train", "density", "--data", str(tiny_demos), "--encoder", str(enc), "--out", str(den), "--steps", "10",
          "--eval-every", "10", "--batch-size", "8"])
    return enc, bc, den


@pytest.mark.parametrize("condition", ["nominal", "perturbed"])
def test_eval_cli_each_condition(trained, tmp_path, condition):
    enc, bc, den = trained
    out = tmp_path / f"{condition}.json"
    assert main(["eval", "--task", "pick-and-drop", "--policy", str(bc), "--encoder", str(enc), "--density", str(den),
                 "--condition", condition, "--episodes", "2", "--workers", "1", "--out", str(out)]) == 0
    s = json.loads(out.read_text())
    assert s["episodes"] == 2 and set(s["rates"]) == {"grasp", "drop"}
    lo, hi = s["rates"]["drop"]["ci95"]
    assert 0 <= lo <= s["rates"]["drop"]["rate"] <= hi <= 1
    assert "rho_bar" in s
    recs = [json.loads(line) for line in out.with_suffix(".jsonl").read_text().splitlines()]
    assert len(recs) == 2 and all({"seed", "length", "grasp_success", "drop_success"} <= set(r) for r in recs)
    if condition == "perturbed":
        assert all(0 <= r["theta"] < math.pi / 2 for r in recs)


def test_eval_expert_row(tmp_path):
    out = tmp_path / "expert.json"
    assert main(["eval", "--task", "push", "--expert", "--condition", "perturbed", "--episodes", "2",
                 "--workers", "1", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["method"] == "expert"


def test_worker_count_does_not_change_results(trained, tmp_path):
    enc, bc, den = trained
    outs = []
    for w in (1, 2):
        out = tmp_path / f"w{w}.json"
        assert main(["eval", "--task", "pick-and-drop", "--policy", str(bc), "--encoder", str(enc), "--density", str(den),
                     "--condition", "perturbed", "--episodes", "2", "--workers", str(w), "--out", str(out)]) == 0
        outs.append(out.with_suffix(".jsonl").read_text())
    assert outs[0] == outs[1]


def test_eval_config_errors():
    with pytest.raises(ValueError, match="exactly one of --policy RUN or --expert"):
        EvalConfig()
    with pytest.raises(ValueError, match="'nominal' or 'perturbed'"):
        EvalConfig(expert=True, condition="windy")
