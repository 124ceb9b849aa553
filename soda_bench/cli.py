"""The ``soda-bench`` command. Thin: parses arguments and calls the library."""

from __future__ import annotations

import argparse
import json
import shlex
import signal
import sys
from pathlib import Path
from typing import Any

from . import atomic
from .envs.config import DYNAMICS
from .errors import ConfigError, Interrupted, RunFailed, SodaBenchError

# design.config.PRESETS' names, written here so that `--help` imports no experiment code (a
# test holds the two equal).
PRESET_NAMES = ("smoke", "demo", "quick", "paper", "paper-literal", "physics", "physics-twin")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not allowed; use an integer >= 1")
    return value


def _make_env(args: argparse.Namespace, **kwargs: Any) -> Any:
    import gymnasium as gym

    from .envs.registration import ENV_IDS

    if args.layout in ENV_IDS:
        return gym.make(ENV_IDS[args.layout], dynamics=args.dynamics, **kwargs)
    return gym.make("soda_bench/TMaze-v0", layout=args.layout, dynamics=args.dynamics, **kwargs)


def cmd_video(args: argparse.Namespace) -> int:
    from .policies import make_policy
    from .video import count_mp4_frames, record_episode, write_mp4

    env = _make_env(args, render_mode="rgb_array", render_beams=not args.no_beams)
    policy = make_policy(args.policy, env.unwrapped.layout, seed=args.seed)
    frames, summary = record_episode(env, policy, seed=args.seed, max_steps=args.max_steps)
    env.close()
    out = write_mp4(frames, args.out, fps=args.fps)
    summary["decoded_frames"] = count_mp4_frames(out)
    print(f"wrote {out}: {json.dumps(summary)}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job for now: a scripted and a random episode in the T-maze, both on video."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for policy, max_steps in (("scripted", None), ("random", args.random_steps)):
        ns = argparse.Namespace(**vars(args))
        ns.policy, ns.max_steps, ns.out = policy, max_steps, out / f"{policy}.mp4"
        ns.no_beams, ns.fps = False, 10
        print(f"[demo] {policy} policy in {args.layout} ({args.dynamics}) ...", flush=True)
        cmd_video(ns)
        results[policy] = str(ns.out)
    print(f"[demo] videos in {out}: {', '.join(results.values())}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from .measure.bench import SECTIONS, bench, format_table

    result = bench(
        tuple(args.sections) or SECTIONS,
        layout=args.layout,
        steps=args.steps,
        physics_steps=args.physics_steps,
        vector_sizes=tuple(args.vector_sizes),
        agent_steps=args.agent_steps,
        workload_episodes=args.workload_episodes,
        gng_steps=args.gng_steps,
        rounds=args.rounds,
        sb3_sizes=tuple(args.sb3_sizes),
        sb3_steps=args.sb3_steps,
        sb3_rounds=args.sb3_rounds,
    )
    print(format_table(result))
    if args.json:
        atomic.write_text(args.json, json.dumps(result, indent=2))
    return 0


def cmd_gng_train(args: argparse.Namespace) -> int:
    from .agents.gng import load_gng
    from .experiments.running.gng_train import describe, train_feature_map

    train_feature_map(
        config=args.config,
        seed=args.seed,
        steps=args.steps,
        restart_every=args.restart_every,
        layout=args.layout,
        out=args.out,
    )
    print(describe(load_gng(args.out)))
    print(f"saved {args.out}")
    return 0


def cmd_gng_show(args: argparse.Namespace) -> int:
    from .experiments.running.gng_train import show

    plot = args.plot or str(Path(args.path).with_suffix(".png"))
    print(show(args.path, plot=plot))
    return 0


def cmd_gng_calibrate(args: argparse.Namespace) -> int:
    from .experiments.running.gng_train import calibrate, calibration_table

    rows = calibrate(
        args.thresholds, args.seeds, steps=args.steps, layout=args.layout, workers=args.workers
    )
    print(calibration_table(rows))
    if args.json:
        atomic.write_text(args.json, json.dumps(rows, indent=2))
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from .experiments.running.single_run import success_by_block, train_agent

    history = train_agent(
        condition=args.condition,
        gng=args.gng,
        episodes=args.episodes,
        seed=args.seed,
        out=args.out,
        layout=args.layout,
    )
    last = history[-1]
    print(f"success per 100 episodes: {[round(x, 2) for x in success_by_block(history)]}")
    print(
        f"last episode: success={last.success} decisions={last.decisions} "
        f"primitive steps={last.steps} return={last.return_:g}"
    )
    print(f"wrote {args.out}/episodes.csv, q_table.npz, last_episode.json, run.json")
    return 0


def _experiment_config(args: argparse.Namespace) -> Any:
    from .experiments.design.config import parse_assignments, resolve, with_overrides

    overrides = parse_assignments(args.set or [])
    for flag in ("workers", "backend", "episodes"):
        value = getattr(args, flag, None)
        if value is not None:
            if flag in overrides:
                raise ConfigError(
                    f"--{flag} {value} and --set {flag}={overrides[flag]!r} both set {flag}; "
                    "give one of them"
                )
            overrides[flag] = value
    if getattr(args, "agents", None):
        if "conditions" in overrides:
            raise ConfigError(
                f"--agents and --set conditions={overrides['conditions']!r} both set the "
                "agents; give one of them"
            )
        overrides["conditions"] = ",".join(args.agents)
    source = getattr(args, "from_", None)
    if source is not None and args.preset is None and args.config is None:
        from .experiments.records.published import read_manifest

        # The published experiment is the base; --set and --agents change it (and are
        # then checked against it, as a preset or file would be).
        cfg = with_overrides(read_manifest(source).config, overrides)
    else:
        cfg = resolve(preset_name=args.preset, file=args.config, overrides=overrides)
    if getattr(args, "hyperparams", None):
        cfg = _with_hyperparams(cfg, args.hyperparams)
    return cfg


def _with_hyperparams(cfg: Any, items: list[str]) -> Any:
    """``cfg`` with the entries of the ``--hyperparams [AGENT=]FILE`` files (rl-zoo style:
    the entry for the layout's env id) for the agents given by import path or entry point; a
    plain FILE applies to each of them, AGENT=FILE to that one."""
    from dataclasses import replace

    from .experiments.lineup.registry import canonical, resolve
    from .experiments.lineup.zoo import sb3_env_id, zoo_entry

    imported = [e for e in map(resolve, cfg.conditions) if e.imported]
    table = dict(cfg.hyperparams)
    for item in items:
        agent, sep, path = item.partition("=")
        if not sep:
            agent, path = "", item
        targets = [e for e in imported if not agent or e.name == canonical(agent)]
        if not targets:
            given = [e.name for e in imported] or "none"
            raise ConfigError(
                f"--hyperparams {item}: "
                + (f"{agent!r} is not" if agent else "no agent here is")
                + f" an agent given by import path or entry point (those here: {given}); the "
                "shipped baselines' hyperparameters are in baselines/"
            )
        for e in targets:
            table[e.name] = zoo_entry(
                path, env_id=sb3_env_id(cfg.layout), space=e.space, agent=e.name, shipped=False
            )
    return replace(cfg, hyperparams=table)


def cmd_project(args: argparse.Namespace) -> int:
    from .experiments.design.config import parse_assignments, resolve
    from .measure.projection import format_projection, project

    preset = args.preset or (None if args.config else "paper")
    target = resolve(
        preset_name=preset, file=args.config, overrides=parse_assignments(args.set or [])
    )
    print(format_projection(project(args.results, target, tuple(args.workers))))
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .experiments.running.runner import reproduce

    cfg = _experiment_config(args)  # every field is checked before anything runs
    command = "soda-bench " + " ".join(shlex.quote(a) for a in args.argv)
    result = reproduce(
        cfg,
        args.out,
        cache_dir=args.cache,
        progress=not args.quiet,
        command=command,
        source=args.from_,
    )
    print(f"[reproduce] report: {result.get('report')}")
    if result.get("video"):
        print(f"[reproduce] video: {result['video']}")
    return 0


def _print_accounting(results: str) -> None:
    """The experiment's state and every agent's runs, before what is drawn from them."""
    from .experiments.records.accounting import summarise
    from .experiments.records.results import open_results

    store, cfg = open_results(results)
    with store:
        acc = summarise(store, cfg)
    print(acc["experiment"])
    print("\n".join(acc["agents"]))


def cmd_plot(args: argparse.Namespace) -> int:
    from .experiments.analysis.report import plot

    _print_accounting(args.results)
    for p in plot(args.results, out=args.out):
        print(p)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from .experiments.analysis.report import write_outputs

    frames = 0 if args.no_video else None  # None: the experiment's own video_frames
    result = write_outputs(
        args.results, video_frames=frames, figures_too=args.figures, out=args.out
    )
    print(result["report"])
    return 0


def cmd_paper(args: argparse.Namespace) -> int:
    from .experiments.analysis.paper import write

    write(args.results, args.out)
    print(f"wrote {Path(args.out) / 'numbers.md'}, numbers.json and figures/*_typical")
    return 0


def cmd_mazes(args: argparse.Namespace) -> int:
    from .experiments.tracks.mazes import describe_ladder

    result = describe_ladder(args.out, routes=args.routes)
    print(f"wrote {len(result['mazes'])} pictures, ladder.md and ladder.json in {args.out}")
    return 0


def _agent_list(text: str) -> list[str]:
    """--agents: comma-separated names, at least one (an empty list would silently mean the
    preset's agents)."""
    agents = [a.strip() for a in text.split(",") if a.strip()]
    if not agents:
        raise argparse.ArgumentTypeError(
            f"{text!r} names no agent; give one or more, comma-separated (soda-a1,ppo)"
        )
    return agents


def cmd_ladder(args: argparse.Namespace) -> int:
    from .experiments.design.config import parse_assignments
    from .experiments.tracks.mazes import format_ladder_report, ladder_report, run_ladder

    if not args.report_only:
        run_ladder(
            args.out,
            overrides=parse_assignments(args.set or []),
            agents=tuple(args.agents),
            budget_steps=args.budget_steps,
            runs=args.runs,
            mazes=args.mazes,
            rungs=tuple(args.rungs) if args.rungs else None,
            workers=args.workers,
            progress=not args.quiet,
        )
    result = ladder_report([args.out, *(args.also or [])], figure=args.figure, routes=args.routes)
    print(format_ladder_report(result))
    for p in result.get("figure", []):
        print(f"wrote {p}")
    return 0


def cmd_tune(args: argparse.Namespace) -> int:
    from .experiments.tracks.tune import TuneConfig, format_study, open_study, tune

    cfg = TuneConfig(
        agent=args.agent,
        trials=args.trials,
        budget_steps=args.budget_steps,
        seed=args.seed,
        reports=args.reports,
        warmup=args.warmup,
        startup_trials=args.startup_trials,
        sampler_seed=args.sampler_seed,
    )
    if args.report_only:
        if not (Path(args.out) / "journal.log").is_file():
            raise ConfigError(f"--out {args.out!r} holds no tuning study (no journal.log in it)")
        study = open_study(cfg, Path(args.out), create=False)
    else:
        study = tune(cfg, args.out, log=(lambda m: None) if args.quiet else print)
    print(format_study(study, cfg))
    return 0


def cmd_generalize(args: argparse.Namespace) -> int:
    from .experiments.tracks.generalize import format_generalize, generalize

    result = generalize(
        args.out,
        agent=args.agent,
        train=args.train,
        test=args.test,
        budget_steps=args.budget_steps,
        eval_mazes=args.eval_mazes,
        soda_mazes=args.soda_mazes,
        soda_budget_steps=args.soda_budget_steps,
        seed=args.seed,
        gng_restart_every=args.gng_restart_every,
    )
    print(format_generalize(result))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from .experiments.records import index
    from .experiments.records.published import export, format_export

    if args.refresh is not None:
        from .experiments.records.refresh import format_refresh, refresh

        if args.to is not None:
            raise ConfigError(
                f"export --refresh {args.refresh} takes no --to: it rewrites the records of the "
                "published directory it names (--results: a store of the same runs)"
            )
        print(format_refresh(refresh(args.refresh, results=args.results)))
        return 0
    if args.results is None or args.to is None:
        raise ConfigError("export needs --results DIR and --to PUBLISHED (or --refresh PUBLISHED)")
    print(format_export(export(args.results, args.to)))
    if Path(args.to).resolve().parent == index.PUBLISHED:  # the repository's own published/
        index.INDEX.write_text(index.render())
        for line in index.problems():
            print(f"soda-bench export: {line}", file=sys.stderr)
        print(f"index: {index.INDEX.relative_to(index.ROOT)} rewritten")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from .experiments.analysis.compare import compare, format_comparison

    result = compare(
        args.results, plots=not args.no_plots, figures_dir=args.figures, at_steps=args.at_steps
    )
    print(format_comparison(result))
    for p in result["figures"]:
        print(f"wrote {p}")
    return 0


def cmd_robustness(args: argparse.Namespace) -> int:
    from .experiments.analysis.robustness import format_robustness, write_robustness

    result, paths = write_robustness(args.results, args.out)
    print(format_robustness(result))
    for p in paths:
        print(f"wrote {p}")
    return 0


def cmd_runs(args: argparse.Namespace) -> int:
    from .experiments.analysis.per_run import format_per_run, per_run

    agents = [a for a in args.agents.split(",") if a] if args.agents else None
    result = per_run(args.results, against=args.against or None, agents=agents, parts=args.parts)
    print(format_per_run(result))
    return 0


def cmd_explore(args: argparse.Namespace) -> int:
    from .experiments.analysis.exploration import explore, format_explore

    agents = [a for a in args.agents.split(",") if a] if args.agents else None
    print(format_explore(explore(args.results, episodes=args.episodes, agents=agents)))
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from .experiments.records.check import check, compare, format_check, format_comparison

    result = check(args.results, repair=args.repair)
    print(format_check(result))
    whole = result.ok or bool(result.repaired) or bool(result.orphans_removed)
    if args.against is None:
        return 0 if whole else 1
    same = compare(args.results, args.against)
    print(format_comparison(same))
    return 0 if whole and same.ok else 1


def cmd_layouts(args: argparse.Namespace) -> int:
    from .envs.layouts import builtin_layouts
    from .envs.loading import load_layout
    from .envs.registration import ENV_IDS

    for name in builtin_layouts():
        lay = load_layout(name)
        print(
            f"{name:10s} {ENV_IDS.get(name, '-'):26s} {lay.width:g} m x {lay.height:g} m, "
            f"start {lay.start[:2]}, goal {lay.goal} (r={lay.goal_radius:g})"
        )
    from .envs.generate import LADDER, describe_maze, ladder_layouts
    from .envs.registration import FAMILY_ID, FAMILY_TEST, FAMILY_TRAIN, LADDER_IDS

    print("generated (docs/mazes.md): any layout may be 'random:seed=N,size=RxC,loops=K,cell=M'")
    for rung, r in LADDER.items():
        routes = [describe_maze(load_layout(s))["path_cells"] for s in ladder_layouts(rung)]
        print(
            f"{rung:10s} {LADDER_IDS[rung]:30s} {r['size']} mazes, {r['junctions']} junction(s) "
            f"on the route, seeds {list(r['seeds'])}, routes of {min(routes)}-{max(routes)} cells"
        )
    print(f"{'family':10s} {FAMILY_ID:30s} training levels {FAMILY_TRAIN}; test {FAMILY_TEST}")
    return 0


def cmd_mjcf(args: argparse.Namespace) -> int:
    from .envs.loading import load_layout
    from .envs.mjcf import build_mjcf

    sys.stdout.write(build_mjcf(load_layout(args.layout)))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="soda-bench", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    def env_args(p: argparse.ArgumentParser) -> None:
        p.add_argument("--layout", default="tmaze", help="shipped layout name or layout file")
        p.add_argument("--dynamics", default="kinematic", choices=DYNAMICS)
        p.add_argument("--seed", type=int, default=0)

    p = sub.add_parser("video", help="write an mp4 of one episode of a reference policy")
    env_args(p)
    p.add_argument("--policy", default="scripted", choices=("random", "scripted"))
    p.add_argument("--out", default="run.mp4")
    p.add_argument("--max-steps", type=_positive_int, default=1000)
    p.add_argument("--fps", type=_positive_int, default=10)
    p.add_argument("--no-beams", action="store_true", help="do not draw the rangefinder beams")
    p.set_defaults(func=cmd_video)

    p = sub.add_parser("demo", help="scripted and random episodes in the T-maze, on video")
    env_args(p)
    p.add_argument("--out", default="demo_out")
    p.add_argument("--random-steps", type=_positive_int, default=600)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser(
        "bench",
        help="speed figures against the raw MuJoCo floor, in interleaved rounds",
        description="Sections: env (core and Gymnasium steps, both casters, physics), vector "
        "(the native vector env per robot-step), agent (A0/A1 primitive steps all-in, GNG "
        "training), compile (numba compile time, cold and cached). Default: all of these. "
        "runner (only when named): a small experiment through the runner on the local pool "
        "and on Ray, 1 and 2 workers: steps/s, parallel efficiency, driver ms per batch. "
        "sb3 (only when named): SB3 PPO and DQN training env-steps/s at n_envs 1, 8, 16, on the "
        "native vector env and on DummyVecEnv.",
    )
    p.add_argument(
        "sections", nargs="*", metavar="SECTION", help="env, vector, agent, compile; runner; sb3"
    )
    p.add_argument("--layout", default="tmaze")
    p.add_argument("--steps", type=_positive_int, default=5000, help="env steps per round")
    p.add_argument("--physics-steps", type=_positive_int, default=500)
    p.add_argument("--agent-steps", type=_positive_int, default=100_000)
    p.add_argument(
        "--workload-episodes",
        type=_positive_int,
        default=300,
        help="episodes of A1 and A0 on published/paper's GNG 0, checked against its runs (300)",
    )
    p.add_argument("--gng-steps", type=_positive_int, default=500_000)
    p.add_argument("--vector-sizes", type=_positive_int, nargs="+", default=[1, 16, 256])
    p.add_argument("--rounds", type=_positive_int, default=5)
    p.add_argument("--sb3-sizes", type=_positive_int, nargs="+", default=[1, 8, 16])
    p.add_argument("--sb3-steps", type=_positive_int, default=4096, help="env steps an SB3 run")
    p.add_argument("--sb3-rounds", type=_positive_int, default=2)
    p.add_argument("--json", help="also write the figures to this JSON file")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("gng", help="train, inspect and calibrate GNG feature maps")
    gng = p.add_subparsers(dest="what", required=True)
    g = gng.add_parser("train", help="train a GNG on a seeded random walk and save it")
    g.add_argument("--config", default="calibrated", choices=("literal", "calibrated"))
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--steps", type=_positive_int, default=500_000)
    g.add_argument(
        "--restart-every",
        type=int,
        default=0,
        metavar="K",
        help="restart the walk at a uniformly drawn free pose every K steps (0: one walk from "
        "the start, as the paper)",
    )
    g.add_argument("--layout", default="tmaze")
    g.add_argument("--out", required=True, help="the .npz file to write")
    g.set_defaults(func=cmd_gng_train)
    g = gng.add_parser("show", help="print a GNG file's summary and draw its prototypes")
    g.add_argument("path")
    g.add_argument("--plot", help="PNG/PDF for the Figure 3 style plot (default: PATH.png)")
    g.set_defaults(func=cmd_gng_show)
    g = gng.add_parser("calibrate", help="unit counts per growth threshold and seed")
    g.add_argument("--thresholds", type=float, nargs="+", required=True)
    g.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    g.add_argument("--steps", type=_positive_int, default=500_000)
    g.add_argument("--layout", default="tmaze")
    g.add_argument("--workers", type=_positive_int, default=2)
    g.add_argument("--json", help="also write the rows to this JSON file")
    g.set_defaults(func=cmd_gng_calibrate)

    p = sub.add_parser("train", help="train one SODA agent (A0, A1, A2 or A1A0) in a maze")
    p.add_argument("--condition", required=True, choices=("A0", "A1", "A2", "A1A0"))
    p.add_argument("--gng", required=True, help="a GNG file from `soda-bench gng train`")
    p.add_argument("--episodes", type=_positive_int, default=500)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--layout", default="tmaze")
    p.add_argument("--out", default="run_out")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("reproduce", help="run the paper's experiment (a preset) end to end")
    p.add_argument("--preset", choices=tuple(PRESET_NAMES))
    p.add_argument("--config", help="a TOML or YAML experiment file (may name a preset)")
    p.add_argument("--set", action="append", metavar="FIELD=VALUE", help="override a field")
    p.add_argument("--out", required=True, help="results directory (resumed if it exists)")
    p.add_argument("--workers", type=int, help="worker processes (0: one per core)")
    p.add_argument("--backend", choices=("local", "ray"))
    p.add_argument("--episodes", type=_positive_int)
    p.add_argument(
        "--agents",
        type=_agent_list,
        help="comma-separated agents: soda-a0, soda-a1, the SB3 baselines (dqn, ppo, ...), "
        "MODULE:ATTR or FILE.py:ATTR (an SB3 algorithm class or an agent factory), or a "
        "soda_bench.agents entry point (docs/plugins.md)",
    )
    p.add_argument(
        "--hyperparams",
        action="append",
        metavar="[AGENT=]FILE",
        help="an rl-zoo-style YAML file of hyperparameters for the agents given by import path "
        "or entry point (AGENT=FILE: for that agent only); repeatable",
    )
    p.add_argument("--cache", help="GNG cache directory (default ~/.cache/soda_bench)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument(
        "--from",
        dest="from_",
        metavar="PUBLISHED",
        help="a published directory (published/NAME): its finished runs are copied into --out "
        "and only the missing ones run; the experiment is the published one unless --preset "
        "or --config is given (then it must match it)",
    )
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser(
        "export",
        help="add a store's finished runs to a published directory (published/NAME)",
        description="Writes one file per finished run not yet published, the GNGs and the "
        "manifest (last, atomically); files already there are never rewritten. The store may "
        "be in use by a running reproduce.",
    )
    p.add_argument("--results", help="a results directory (its store)")
    p.add_argument("--to", help="the published directory, e.g. published/paper")
    p.add_argument(
        "--refresh",
        metavar="PUBLISHED",
        help="instead: bring a published directory's records up to this soda_bench, no run "
        "file changed: run keys under its rule, and the steps_spent a run lacks where its data "
        "fix it (with --results: a store whose runs equal the published ones)",
    )
    p.set_defaults(func=cmd_export)

    p = sub.add_parser(
        "project",
        help="project an experiment's wall time from a measured results store",
        description="Agent time per primitive step and episode lengths come from --results; "
        "the target is a preset or config (default: paper). Wall time on W workers is "
        "max(total / W, longest run).",
    )
    p.add_argument("--results", required=True, help="a results directory that holds runs")
    p.add_argument("--preset", choices=tuple(PRESET_NAMES))
    p.add_argument("--config", help="a TOML or YAML experiment file (may name a preset)")
    p.add_argument("--set", action="append", metavar="FIELD=VALUE", help="override a field")
    p.add_argument("--workers", type=_positive_int, nargs="+", default=[2, 16, 64, 240])
    p.set_defaults(func=cmd_project)

    p = sub.add_parser(
        "paper",
        help="the paper's experiment point by point: every number docs/paper.md quotes",
        description="Completion over time and at the end, A1's lead over A0 window by window, "
        "who learned and when, the decisions and steps of learned solutions, A0 routes, GNG "
        "sizes and walks against their runs, each learned A1 run's route through the distinctive "
        "states (replayed from its checkpoint), a typical solution (figures 6-7).",
    )
    p.add_argument("--results", required=True, help="a results or published directory")
    p.add_argument("--out", required=True, help="where numbers.md, numbers.json and figures/ go")
    p.set_defaults(func=cmd_paper)

    p = sub.add_parser("plot", help="figures 3-7 from a results store or published directory")
    p.add_argument("--results", required=True, help="a results or published directory")
    p.add_argument("--out", help="where figures/ goes (default: --results)")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser(
        "report", help="report.md (and the video) from a results store or published directory"
    )
    p.add_argument("--results", required=True, help="a results or published directory")
    p.add_argument(
        "--out", help="where report.md, summary.json and the video go (default: --results)"
    )
    p.add_argument("--figures", action="store_true", help="also draw figures 3-7 (as plot does)")
    p.add_argument("--no-video", action="store_true")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("compare", help="IQM, bootstrap CIs and P(improvement) per agent")
    p.add_argument(
        "--results",
        required=True,
        action="append",
        help="a results directory; repeat it to compare agents run into separate stores (same "
        "maze, budget_steps and max_episode_steps); LABEL=DIR names that store's agents "
        "'AGENT (LABEL)', to set one agent's variants side by side",
    )
    p.add_argument("--figures", help="where the figures go (default: the first --results/figures)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument(
        "--at-steps",
        type=int,
        metavar="N",
        help="score every run on the episodes it had finished within its first N primitive "
        "steps (its curve at a smaller budget; at most each source's budget)",
    )
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser(
        "robustness",
        help="final completion and steps a success against the challenge's level, per agent",
        description="The robustness figure (docs/robustness.md): one results directory per "
        "level (read from its config), each agent's final completion and primitive steps a "
        "success against the level, +-1 s.e. with the GNG as the unit.",
    )
    p.add_argument(
        "--results", required=True, action="append", help="a results directory: one a level"
    )
    p.add_argument("--out", required=True, help="where the figure and its table go")
    p.set_defaults(func=cmd_robustness)

    p = sub.add_parser(
        "runs",
        help="every finished run on one line, beside another agent's run of the same seeds",
        description="Per run: episodes to 50%% and 90%% (100-episode window), and over its "
        "last 10%% of episodes the success rate, the steps (mean, least) and decisions of a "
        "success; beside it the --against agent's run of the same seeds and the first episode "
        "that differs. Protocol: soda_bench/experiments/analysis/per_run.py.",
    )
    p.add_argument(
        "--results",
        required=True,
        action="append",
        help="a results store or published directory; repeat it for agents run apart (same "
        "maze, seed, GNGs, episodes and limits)",
    )
    p.add_argument("--against", default="A1", help="the agent each run is set beside ('' none)")
    p.add_argument("--agents", help="comma-separated agents to list (default: all but --against)")
    p.add_argument(
        "--parts",
        action="store_true",
        help="replay each SODA run's next episode from its final checkpoint: its steps of "
        "trajectory-following, hill-climbing and learned climbing",
    )
    p.set_defaults(func=cmd_runs)

    p = sub.add_parser(
        "tune",
        help="search an SB3 baseline's hyperparameters with Optuna (TPE, median pruner)",
        description="Runs an Optuna study (rl-baselines3-zoo's TPE sampler and median pruner, "
        "its search spaces, PPO's and A2C's activation included: "
        "soda_bench/experiments/lineup/search.py) of "
        "one shipped SB3 baseline on the T-maze, on the tuning seed (no evaluation uses it). "
        "A trial is one run of --budget-steps primitive steps scored as compare scores it (its "
        "last 10%% of episodes' success rate). The study lives in --out (Optuna's journal "
        "file, checkpoints of trials in flight, trials.csv, best.yml); the same command goes on "
        "with an interrupted study, losing nothing. docs/baselines.md has the studies' results.",
    )
    p.add_argument("--agent", required=True, help="ppo, a2c, dqn, dqn-options or ppo-options")
    p.add_argument("--out", required=True, help="the study's directory")
    p.add_argument("--trials", type=int, default=30, help="finished trials to run to (30)")
    p.add_argument(
        "--budget-steps", type=int, default=6_500_000, help="primitive steps a trial (6.5 M)"
    )
    p.add_argument("--seed", type=int, default=900, help="tuning seed (900: no evaluation's)")
    p.add_argument("--reports", type=int, default=10, help="intermediate values a trial (10)")
    p.add_argument(
        "--warmup", type=float, default=0.5, help="share of a budget before pruning (0.5)"
    )
    p.add_argument("--startup-trials", type=int, default=5, help="trials before pruning (5)")
    p.add_argument("--sampler-seed", type=int, default=0, help="the TPE sampler's seed (0)")
    p.add_argument("--report-only", action="store_true", help="print the study; run nothing")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser(
        "explore",
        help="how much of the maze each SODA run's first episodes cover (replayed, checked)",
        description="Replays each SODA run's first episodes from its seed on its GNG, each "
        "checked against the stored episode, on an env that records the path: per run, the "
        "share of the reachable free area visited after each episode (cumulative), the first "
        "episode that entered the goal region, and its GNG walk's coverage. Protocol: "
        "soda_bench/experiments/analysis/exploration.py.",
    )
    p.add_argument(
        "--results", required=True, action="append", help="a results store or published directory"
    )
    p.add_argument("--episodes", type=int, default=5, help="first episodes to replay (1-100)")
    p.add_argument("--agents", help="comma-separated SODA agents (default: all of them)")
    p.set_defaults(func=cmd_explore)

    p = sub.add_parser(
        "check",
        help="check a results store (SQLite integrity, runs, checkpoints, GNGs); --repair",
        description="Exit status 0: the store is whole (or was repaired); 1: problems found.",
    )
    p.add_argument("--results", required=True)
    p.add_argument(
        "--repair", action="store_true", help="reset inconsistent runs so they are redone"
    )
    p.add_argument(
        "--against",
        help="a published directory or store: are the finished runs its runs, episode for "
        "episode (wall time aside)? Exit 1 if any differs",
    )
    p.set_defaults(func=cmd_check)

    p = sub.add_parser(
        "mazes",
        help="the difficulty ladder's mazes drawn and described (docs/mazes.md)",
        description="A picture of every ladder maze (the env's renderer), its graph, and with "
        "--routes its A0 route from the exact lattice search (minutes a maze).",
    )
    p.add_argument("--out", required=True, help="where the pictures, ladder.md and ladder.json go")
    p.add_argument("--routes", action="store_true", help="also search each maze's A0 route")
    p.set_defaults(func=cmd_mazes)

    p = sub.add_parser(
        "ladder",
        help="SODA and a baseline on each rung of the maze ladder, and the figure",
        description="One experiment per maze (its own GNG), into OUT/RUNG-MAZE/ (resumed when "
        "given again); then, per rung, the IQM of final success with its 95% interval.",
    )
    p.add_argument("--out", required=True)
    p.add_argument(
        "--agents",
        type=_agent_list,
        default=["A0", "A1", "ppo"],
    )
    p.add_argument("--budget-steps", type=_positive_int, default=5_000_000)
    p.add_argument("--runs", type=_positive_int, default=2, help="runs of each agent a maze")
    p.add_argument("--mazes", type=_positive_int, default=2, help="mazes of each rung (of 4)")
    p.add_argument("--rungs", nargs="+", help="rungs to run (default: all)")
    p.add_argument("--workers", type=int, default=0)
    p.add_argument("--figure", help="the figure's path, without suffix (PNG and PDF)")
    p.add_argument(
        "--set",
        action="append",
        metavar="FIELD=VALUE",
        help="override a field of every maze's experiment (e.g. gng_restart_every=1000)",
    )
    p.add_argument(
        "--also",
        action="append",
        metavar="DIR",
        help="another ladder directory whose runs join the report (other agents, the same "
        "mazes and budget); repeatable",
    )
    p.add_argument("--report-only", action="store_true", help="only the report of what ran")
    p.add_argument(
        "--routes",
        action="store_true",
        help="search each maze's A0 route (minutes a maze the first time, cached) and draw the "
        "figure against the rung's optimal A0 steps",
    )
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_ladder)

    p = sub.add_parser(
        "generalize",
        help="the generalisation track: SB3 trained on some mazes, tested on held-out ones",
        description="An SB3 baseline trained across the training family and evaluated greedily "
        "on training and held-out test mazes; SODA A1 from scratch on each of a few test mazes "
        "(its GNG is per maze). Protocol: soda_bench/experiments/tracks/generalize.py.",
    )
    p.add_argument("--out", required=True)
    p.add_argument("--agent", default="ppo", help="a shipped SB3 baseline on A0 (ppo, dqn, a2c)")
    p.add_argument("--train", help="the training family (default: MazeFamily-v0's levels)")
    p.add_argument("--test", help="the test family (default: its held-out levels)")
    p.add_argument("--budget-steps", type=_positive_int, default=2_000_000)
    p.add_argument("--eval-mazes", type=_positive_int, default=20)
    p.add_argument("--soda-mazes", type=int, default=5)
    p.add_argument("--soda-budget-steps", type=_positive_int, default=2_000_000)
    p.add_argument(
        "--gng-restart-every",
        type=int,
        default=0,
        help="restart SODA's GNG walks at a uniformly drawn free pose every N steps (0: never)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_generalize)

    p = sub.add_parser("layouts", help="list the shipped layouts and their Gymnasium ids")
    p.set_defaults(func=cmd_layouts)

    p = sub.add_parser("mjcf", help="print the MJCF generated for a layout")
    p.add_argument("--layout", default="tmaze")
    p.set_defaults(func=cmd_mjcf)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv  # the command as given, for the report
    try:
        return args.func(args)
    except (Interrupted, KeyboardInterrupt) as err:
        # Stopping: more Ctrl-Cs must not turn the exit into a traceback.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        print(f"soda-bench: {err or 'interrupted'}", file=sys.stderr)
        return 130
    except RunFailed as err:
        print(f"soda-bench: error: {err}", file=sys.stderr)
        return 1
    except SodaBenchError as err:  # the user's to fix; anything else is a bug: a traceback
        print(f"soda-bench: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `soda-bench compare ... | head`: the reader left, quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
