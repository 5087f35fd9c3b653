import json

import numpy as np
import pytest

from b2m.cli import main
from b2m.data import open_dataset


def test_tasks_lists_spaces(capsys):
    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    assert "pick-and-drop" in out and "push" in out and "Box(0, 255, (64, 64, 3), uint8)" in out


def test_collect_inspect_and_refuse_overwrite(tmp_path, capsys):
    out = tmp_path / "push.hdf5"
    assert main(["collect", "demos", "--task", "push", "--episodes", "2", "--seed", "1", "--out", str(out)]) == 0
    with open_dataset(out) as ds:
        assert ds.task == "push" and len(ds.episodes) == 2
    assert "failed ones left out" in capsys.readouterr().out
    before = out.read_bytes()
    assert main(["collect", "demos", "--task", "push", "--episodes", "2", "--out", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert out.read_bytes() == before  # nothing lost
    assert not list(tmp_path.glob("*.tmp"))
    assert main(["inspect", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes"] == 2 and summary["image_size"] == [64, 64, 3]
    assert (tmp_path / "push_sheet.png").stat().st_size > 0
    assert (tmp_path / "push_episode.gif").stat().st_size > 0


def test_collect_demos_with_injected_noise_says_so_in_the_file(tmp_path):
    plain, noisy = tmp_path / "plain.hdf5", tmp_path / "noisy.hdf5"
    for out, extra in ((plain, []), (noisy, ["--inject-noise", "0.01"])):
        assert main(["collect", "demos", "--episodes", "1", "--out", str(out), *extra]) == 0
    with open_dataset(plain) as a, open_dataset(noisy) as b:
        assert "inject_noise" not in a.env_args and b.env_args["inject_noise"] == 0.01
        ea, eb = a.episode(a.episodes[0]), b.episode(b.episodes[0])
        n = min(len(ea), len(eb))
        assert not np.allclose(ea.ee_pos[:n], eb.ee_pos[:n], atol=1e-3)  # the noise moved the arm
    from b2m.config import CollectDemosConfig

    with pytest.raises(ValueError, match="--inject-noise must be a finite std >= 0"):
        CollectDemosConfig(inject_noise=-1.0)


def test_collect_explore(tmp_path):
    out = tmp_path / "explore.hdf5"
    assert main(["collect", "explore", "--episodes", "2", "--steps-per-episode", "20", "--out", str(out)]) == 0
    with open_dataset(out) as ds:
        assert [ds.lengths[n] for n in ds.episodes] == [20, 20]
        assert len(ds.valid) == 1


@pytest.mark.parametrize(
    "argv, message",
    [
        (["collect", "demos", "--task", "stack"], "unknown task 'stack'"),
        (["collect", "demos", "--image-size", "50"], "--image-size must be one of"),
        (["inspect", "/nonexistent/file.hdf5"], "no such file"),
        (["frobnicate"], "unknown command"),
    ],
)
def test_bad_inputs_get_one_line_errors(argv, message, capsys):
    with pytest.raises(SystemExit) if argv[0] == "collect" else _nullcontext():
        rc = main(argv)
        assert rc == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_interrupted_collect_leaves_no_file(tmp_path, monkeypatch):
    import b2m.data.collect as collect

    calls = {"n": 0}
    real = collect.record_episode

    def boom(*a, **k):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(collect, "record_episode", boom)
    out = tmp_path / "x.hdf5"
    assert main(["collect", "demos", "--episodes", "3", "--out", str(out)]) == 130
    assert not out.exists() and not list(tmp_path.iterdir())


class _nullcontext:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_version(capsys):
    import b2m

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"b2m {b2m.__version__}"


def test_an_out_of_the_wrong_kind_is_refused_before_any_work(tmp_path, capsys):
    (tmp_path / "folder").mkdir()
    (tmp_path / "a-file").write_text("x")
    assert main(["collect", "demos", "--task", "push", "--episodes", "1", "--out", str(tmp_path / "folder")]) == 2
    assert "is a folder; --out names the .hdf5 file to write" in capsys.readouterr().err
    assert main(["reproduce", "--preset", "smoke", "--out", str(tmp_path / "a-file")]) == 2
    assert "is a file; --out names the results folder" in capsys.readouterr().err
    assert list((tmp_path / "folder").iterdir()) == [] and (tmp_path / "a-file").read_text() == "x"
