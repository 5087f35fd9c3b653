"""The ``b2m`` command line: ``b2m <command> [<subcommand>] [--flags]``.

Each (sub)command is one frozen config dataclass in :mod:`b2m.config`, parsed by tyro, and
one runner function. Bad input ends with a one-line ``error:`` message and exit code 2.
"""

from __future__ import annotations

import importlib
import json
import sys
from dataclasses import dataclass
from typing import Any, Callable

import tyro

from b2m import config as C


@dataclass(frozen=True)
class TasksConfig:
    """List the registered tasks and their spaces."""


def run_tasks(cfg: TasksConfig) -> None:
    from b2m.envs import GYM_IDS, TASKS, make_env

    for name in TASKS:
        env = make_env(name)
        print(f"{name}  (gymnasium id {GYM_IDS[name]}, time limit {env.max_steps} steps)")
        print(f"  action:      {env.action_space}")
        print(f"  observation: {env.observation_space}")
        env.close()


def run_collect_demos(cfg: C.CollectDemosConfig) -> None:
    from b2m.data.collect import collect_demos

    r = collect_demos(cfg)
    print(f"wrote {r['path']}: {r['episodes']} demonstrations; {r['dropped_failures']} failed ones left out")


def run_collect_explore(cfg: C.CollectExploreConfig) -> None:
    from b2m.data.collect import collect_explore

    r = collect_explore(cfg)
    print(f"wrote {r['path']}: {r['episodes']} exploration episodes")


def run_inspect(cfg: C.InspectConfig) -> None:
    from b2m.data.inspect import inspect_dataset

    print(json.dumps(inspect_dataset(cfg.path, cfg.episode), indent=2))


def _lazy(module: str, fn: str) -> Callable[[Any], Any]:
    """A runner imported only when its command runs (keeps `b2m tasks` free of torch)."""
    return lambda cfg: getattr(importlib.import_module(module), fn)(cfg)


# (command words) -> (config class, runner)
COMMANDS: dict[tuple[str, ...], tuple[type, Callable[[Any], Any]]] = {
    ("tasks",): (TasksConfig, run_tasks),
    ("collect", "demos"): (C.CollectDemosConfig, run_collect_demos),
    ("collect", "explore"): (C.CollectExploreConfig, run_collect_explore),
    ("inspect",): (C.InspectConfig, run_inspect),
}


def _register_optional() -> None:
    """Commands whose configs live beside torch-based code."""
    extra = {
        ("train", "encoder"): ("TrainEncoderConfig", "b2m.train.encoder", "run"),
        ("train", "policy"): ("TrainPolicyConfig", "b2m.train.policy", "run"),
        ("train", "density"): ("TrainDensityConfig", "b2m.train.density", "run"),
        ("ensemble",): ("EnsembleDensityConfig", "b2m.train.density", "run_ensemble"),
        ("calibrate", "policy"): ("CalibratePolicyConfig", "b2m.train.policy", "recalibrate"),
        ("calibrate", "density"): ("CalibrateDensityConfig", "b2m.train.density", "recalibrate"),
        ("diagnose", "encoder"): ("DiagnoseEncoderConfig", "b2m.train.diagnostics", "run_diagnose"),
        ("diagnose", "density"): ("DiagnoseDensityConfig", "b2m.evaluate.density_diagnostics", "run"),
        ("collect", "rollouts"): ("CollectRolloutsConfig", "b2m.evaluate.harvest", "run"),
        ("eval",): ("EvalConfig", "b2m.evaluate.cli", "run"),
        ("score",): ("ScoreConfig", "b2m.evaluate.score", "run"),
        ("reproduce",): ("ReproduceConfig", "b2m.evaluate.reproduce", "run"),
    }
    for words, (cfg_name, module, fn) in extra.items():
        if hasattr(C, cfg_name):
            COMMANDS[words] = (getattr(C, cfg_name), _lazy(module, fn))


def _usage(group: str | None = None) -> str:
    """Every command, or those of one ``group`` (a first word such as ``train``)."""
    lines = ["usage: b2m <command> [--help]    (b2m --version: the installed version)", "", "commands:"]
    for words, (cls, _) in COMMANDS.items():
        if group is not None and words[0] != group:
            continue
        doc = (cls.__doc__ or "").strip().splitlines()[0]
        lines.append(f"  {' '.join(words):<18} {doc}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    _register_optional()
    argv = list(sys.argv[1:] if argv is None else argv)
    for n in (2, 1):
        words = tuple(argv[:n])
        if words in COMMANDS:
            cls, runner = COMMANDS[words]
            break
    else:
        if not argv or argv[0] in ("-h", "--help"):
            print(_usage())
            return 0
        group = argv[0] if any(len(w) > 1 and w[0] == argv[0] for w in COMMANDS) else None
        if group is not None and argv[1:2] in ([], ["-h"], ["--help"]):
            print(_usage(group))
            return 0
        if argv[0] == "--version":
            from b2m import __version__

            print(f"b2m {__version__}")
            return 0
        print(f"error: unknown command {' '.join(argv[:2])!r}\n\n{_usage(group)}", file=sys.stderr)
        return 2
    try:
        cfg = tyro.cli(cls, args=argv[len(words):], prog=f"b2m {' '.join(words)}", description=cls.__doc__)
        runner(cfg)
    except (ValueError, FileExistsError, FileNotFoundError, KeyError) as e:
        # Expected, user-fixable problems: one line, no traceback.
        msg = e.args[0] if isinstance(e, KeyError) and e.args else e
        print(f"error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; finished outputs are kept, partial ones were removed", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
