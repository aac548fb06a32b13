"""``xv15`` command line: trim, linearize, design, bench, sim, demo, train, evaluate.

Units at this edge are the XV-15 literature's (kt, ft, lb, deg, in); the model is SI inside.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path


def _need(module: str, extra: str):
    try:
        return __import__(module)
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise SystemExit(
            f"xv15: this command needs {module!r}: pip install 'xv15gym[{extra}]'"
        ) from exc


def _finite(text: str) -> float:
    """argparse type: a finite number (NaN or inf would reach the solver and the JSON output)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def _finite_list(text: str) -> list[float]:
    """argparse type: a comma-separated list of finite numbers."""
    vals = [_finite(t.strip()) for t in str(text).split(",") if t.strip()]
    if not vals:
        raise argparse.ArgumentTypeError(f"no number in {text!r}")
    return vals


def _condition_args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument(
        "--airspeed-kt",
        type=_finite_list,
        default=[0.0],
        help="calibrated airspeed, kt (comma list: sweep)",
    )
    ap.add_argument("--nacelle-deg", type=_finite, default=90.0, help="90 helicopter, 0 airplane")
    ap.add_argument("--flap-deg", type=_finite, default=40.0)
    ap.add_argument("--weight-lb", type=_finite, default=None)
    ap.add_argument("--altitude-ft", type=_finite, default=0.0)
    ap.add_argument("--gamma-deg", type=_finite, default=0.0, help="flight-path angle")
    ap.add_argument("--turn-rate-deg-s", type=_finite, default=0.0)


def _conditions(args) -> list:
    from control_design.trim import TrimCondition
    from xv15gym.model import units as U

    speeds = args.airspeed_kt
    return [
        TrimCondition(
            airspeed=v * U.KT,
            nacelle=math.radians(args.nacelle_deg),
            flap=math.radians(args.flap_deg),
            altitude=args.altitude_ft * U.FT,
            gamma=math.radians(args.gamma_deg),
            turn_rate=math.radians(args.turn_rate_deg_s),
            weight=None if args.weight_lb is None else args.weight_lb * U.LBF,
        )
        for v in speeds
    ]


def cmd_trim(args) -> int:
    _need("casadi", "design")
    from control_design.trim import Trimmer, summary

    tr = Trimmer()
    if args.library:
        from control_design.trim_library import generate

        res = generate(trimmer=tr, progress=not args.json)
        if args.json:
            print(json.dumps(res, indent=1))
        else:
            state = "written" if res["written"] else "unchanged (already current)"
            print(f"xv15 trim --library: {res['points']} points, {state}: {res['library']}")
        return 0
    if args.corridor:
        from control_design.corridor import run_corridor

        out = run_corridor(tr, Path(args.out), progress=not args.json)
        if args.json:
            print(json.dumps(out, indent=1))
        return 0 if out["converged_fraction"] >= 0.9 else 1
    conds = _conditions(args)
    if args.free_nacelle:
        results = [tr.trim_min_power(c) for c in conds]
    else:
        results = tr.sweep(conds)
    recs = [summary(tr.params, r) for r in results]
    if args.json:
        print(json.dumps(recs[0] if len(recs) == 1 else recs, indent=1))
    else:
        for s in recs:
            print(
                f"{s['airspeed_kt']:6.1f} kt nacelle {s['nacelle_deg']:4.0f}: "
                f"{'converged' if s['converged'] else 'NOT CONVERGED'} (res {s['residual']:.1e}) "
                f"pitch {s['pitch_deg']:6.2f} deg, long stick {s['long_stick_in']:5.2f} in, "
                f"collective {s['collective_deg']:5.2f} deg, "
                f"thrust/rotor {s['thrust_per_rotor_lb'][1]:6.0f} lb, "
                f"power {s['power_shp']:6.0f} shp ({s['power_fraction_of_mcp']:.0%} of max. "
                "continuous)"
            )
    return 0 if all(s["converged"] for s in recs) else 1


def cmd_linearize(args) -> int:
    _need("casadi", "design")
    _need("control", "design")
    from control_design.linearize import linearize, mode_table, to_statespace
    from control_design.trim import Trimmer

    tr = Trimmer()
    r = tr.trim(_conditions(args)[0])
    if not r.converged:
        print(f"xv15 linearize: trim did not converge ({r.message})", file=sys.stderr)
        return 1
    a, b, _, _ = linearize(tr.params, r)
    sys_ = to_statespace(a, b)
    rows = mode_table(a)
    if args.json:
        print(
            json.dumps(
                {
                    "states": list(sys_.state_labels),
                    "inputs": list(sys_.input_labels),
                    "modes": rows,
                },
                indent=1,
            )
        )
        return 0
    print(f"{'eigenvalue':>26}  {'wn rad/s':>9} {'zeta':>7}  mode")
    for m in rows:
        ev = complex(m["real"], m["imag"])
        print(
            f"{ev.real:12.4f} {ev.imag:+12.4f}j  {m['wn_rad_s']:9.3f} {m['zeta']:7.3f}  {m['mode']}"
        )
    return 0


def cmd_bench(args) -> int:
    if args.from_json:
        try:
            res = json.loads(Path(args.from_json).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise SystemExit(f"xv15 bench: cannot read the run {args.from_json}: {exc}") from exc
    else:
        from benchmarks.run import run_benchmarks

        res = run_benchmarks(quick=args.quick)
    if args.save_json:
        Path(args.save_json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.save_json).write_text(json.dumps(res, indent=1) + "\n", encoding="utf-8")
    if args.markdown or args.readme:
        from benchmarks.report import markdown, update_readme

        table = markdown(res)
        if args.readme:
            try:
                update_readme(Path(args.readme), table)
            except (OSError, ValueError) as exc:
                raise SystemExit(f"xv15 bench: {exc}") from exc
        print(table, end="")
    else:
        print(json.dumps(res, indent=1) if args.json else res)
    return 0


def cmd_sim(args) -> int:
    _need("casadi", "design")
    import jax
    import jax.numpy as jnp
    import numpy as np

    from control_design.trim import TrimCondition, Trimmer, sim_state, summary
    from xv15gym.model import units as U
    from xv15gym.model.integrate import REAL_BLADES, SimConfig
    from xv15gym.model.params import load_params
    from xv15gym.model.pytree import replace
    from xv15gym.model.types import calm_environment
    from xv15gym.simulate import LOG_COLUMNS, first_divergence, fly, write_csv

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    tr = Trimmer()
    r = tr.trim(
        TrimCondition(
            airspeed=0.0,
            nacelle=math.radians(90),
            flap=math.radians(40),
            altitude=args.altitude_ft * U.FT,
        )
    )
    ts = summary(tr.params, r)
    if not r.converged:
        print("xv15 sim: hover trim did not converge", file=sys.stderr)
        return 1
    t_trim = time.perf_counter() - t0
    p32 = load_params(dtype=jnp.float32)
    x0, c0 = sim_state(r, jnp.float32, tr.params)
    config = REAL_BLADES if args.real_blades else SimConfig()
    n = int(round(args.duration / config.dt))
    t = np.arange(n) * config.dt
    coll = np.where(
        t >= args.step_time, float(c0.collective) + args.collective_step, float(c0.collective)
    )
    sched = jax.tree_util.tree_map(lambda a: jnp.full((n,), a, jnp.float32), c0)
    sched = replace(sched, collective=jnp.asarray(coll, jnp.float32))
    t1 = time.perf_counter()
    _, logs = jax.jit(fly, static_argnames="config")(
        p32, x0, sched, calm_environment(), jax.random.PRNGKey(args.seed), config=config
    )
    logs = jax.tree_util.tree_map(np.asarray, logs)
    t_fly = time.perf_counter() - t1
    write_csv(out / "flight.csv", logs)
    (out / "flight_columns.txt").write_text("\n".join(f"{c}: {d}" for c, d in LOG_COLUMNS) + "\n")
    reason = first_divergence(logs, config)
    alt = logs["altitude_ft"]
    summary_rec = {
        "trim": {
            k: ts[k]
            for k in (
                "pitch_deg",
                "long_stick_in",
                "collective_deg",
                "thrust_per_rotor_lb",
                "power_shp",
                "rotor_rpm",
            )
        },
        "integration": {
            "dt_s": config.dt,
            "substeps": config.substeps,
            "runge_kutta_stages": config.stages,
            "rotor_azimuths": config.rotor_azimuths,  # null: the real blades
        },
        "collective_step": args.collective_step,
        "step_time_s": args.step_time,
        "duration_s": args.duration,
        "altitude_gain_ft": float(alt[-1] - alt[0]),
        "max_climb_rate_fpm": float(np.max(logs["vertical_speed_fpm"])),
        "max_abs_pitch_deg": float(np.max(np.abs(logs["theta_deg"]))),
        "max_abs_roll_deg": float(np.max(np.abs(logs["phi_deg"]))),
        "rotor_rpm_range": [float(np.min(logs["rotor_rpm"])), float(np.max(logs["rotor_rpm"]))],
        "diverged": reason,
        "trim_wall_s": t_trim,
        "flight_wall_s_incl_compile": t_fly,
        "outputs": [str(out / "flight.csv"), str(out / "flight.png")],
    }
    try:
        _plot(out / "flight.png", logs)
    except ImportError:
        summary_rec["outputs"] = [str(out / "flight.csv")]
        print(
            "xv15 sim: matplotlib not installed, no plot (pip install 'xv15gym[sim]')",
            file=sys.stderr,
        )
    print(json.dumps(summary_rec, indent=1))
    return 0 if reason is None else 2


def _plot(path: Path, logs: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = logs["time_s"]
    fig, ax = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    panels = [
        ("altitude_ft", "altitude (ft)"),
        ("vertical_speed_fpm", "rate of climb (ft/min)"),
        ("theta_deg", "pitch (deg)"),
        ("phi_deg", "roll (deg)"),
        ("rotor_rpm", "rotor speed (rpm)"),
        ("power_shp", "engine power (shp)"),
    ]
    for a, (k, lab) in zip(ax.flat, panels, strict=True):
        a.plot(t, logs[k])
        a.set_ylabel(lab)
        a.grid(True, alpha=0.3)
    for a in ax[-1]:
        a.set_xlabel("time (s)")
    fig.suptitle("XV-15 from hover trim: thrust-lever step (xv15 sim)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def cmd_design(args) -> int:
    _need("casadi", "design")
    _need("control", "design")
    from control_design.design import check_committed, run_design

    if args.check:
        ok, msg = check_committed(progress=not args.quiet)
        print(msg)
        return 0 if ok else 1
    res = run_design(progress=not args.quiet, keep_plants=bool(args.report))
    rec = res["provenance"]
    failed = [p for p in rec["points"] if not p["all_targets_met"]]
    print(
        json.dumps(
            {
                "points": len(rec["points"]),
                "all_targets_met": len(rec["points"]) - len(failed),
                "failed": failed,
                "wall_s": rec["wall_s"],
                "gain_table": str(res["table_path"]),
            },
            indent=1,
        )
    )
    if args.report:
        from control_design.report import write_report

        paths = write_report(res, Path(args.report))
        print(f"xv15 design: report in {paths['index']}")
    return 0


def cmd_demo(args) -> int:
    from xv15gym.demo import run_demo

    summ = run_demo(
        Path(args.out), compare=not args.no_compare, scas=not args.sas_only, view=args.view
    )
    print(json.dumps(summ, indent=1))
    ok = summ["completed"] and not summ["envelope_exceedances"]
    ok = ok and summ["landing_distance_from_start_m"] <= 200.0
    return 0 if ok else 2


def _env_kwargs(args) -> dict:
    """The env keywords of ``--env-kwargs`` (a JSON object) with ``--turbulence`` and
    ``--action-repeat`` over it."""
    kw = {}
    if args.env_kwargs:
        try:
            kw = json.loads(args.env_kwargs)
        except json.JSONDecodeError as exc:
            raise SystemExit(f"xv15: --env-kwargs is not a JSON object: {exc}") from None
        if not isinstance(kw, dict):
            raise SystemExit("xv15: --env-kwargs must be a JSON object, e.g. '{\"wind_kt\": 10}'")
    for name in ("turbulence", "action_repeat"):
        v = getattr(args, name, None)
        if v is not None:
            kw[name] = v
    return kw


def cmd_train(args) -> int:
    out = Path(args.out)
    kw = _env_kwargs(args)
    from xv15gym.envs.make import make_params

    try:
        make_params(args.env, **kw)  # bad keywords end here, before any compile
    except (TypeError, ValueError) as exc:
        print(f"xv15 train: {exc}", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    if args.trainer == "jax":
        from xv15gym.rl.train_jax import train_ppo

        bar = _bar(args.timesteps, "PPO (rejax)", not args.quiet)

        def progress(steps, ret, length):
            if bar is not None:
                bar.n = min(steps, bar.total)
                bar.set_postfix(mean_return=f"{ret:.1f}")
                bar.refresh()

        policy, hist = train_ppo(
            args.env,
            kw,
            total_timesteps=args.timesteps,
            num_envs=args.num_envs or 256,
            seed=args.seed,
            eval_every=max(1, args.timesteps // 20),
            progress=progress,
        )
        if bar is not None:
            bar.close()
    else:
        _need("stable_baselines3", "rl")
        from xv15gym.rl.train_sb3 import train_ppo

        policy, hist = train_ppo(
            args.env,
            kw,
            total_timesteps=args.timesteps,
            num_envs=args.num_envs or 64,
            out=out,
            seed=args.seed,
            progress=not args.quiet,
        )
    command = " ".join(["xv15", *sys.argv[1:]]) if sys.argv[1:2] == ["train"] else "xv15 train"
    policy = type(policy)(**{**policy.__dict__, "meta": {**policy.meta, "command": command}})
    files = [str(f) for f in policy.save(out / "policy")]
    (out / "history.json").write_text(json.dumps(hist, indent=1) + "\n")
    files.append(str(out / "history.json"))
    try:
        from xv15gym.rl.evaluate import learning_curve

        files.append(
            str(learning_curve(hist, out / "learning_curve.png", f"{args.env} ({args.trainer})"))
        )
    except ImportError:
        pass
    rec = {
        "trainer": args.trainer,
        "env_id": args.env,
        "env_kwargs": kw,
        "env_steps": policy.meta["total_timesteps"],
        "wall_s": policy.meta["wall_s"],
        "env_steps_per_s": round(hist["env_steps_per_s"]),
        "final_mean_return": hist["mean_return"][-1] if hist["mean_return"] else None,
        "files": files,
    }
    print(json.dumps(rec, indent=1))
    return 0


def _bar(total: int, desc: str, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, desc=desc, unit="step", unit_scale=True, file=sys.stderr)


def cmd_evaluate(args) -> int:
    from xv15gym.model.params import DataError
    from xv15gym.rl.evaluate import compare, figure, markdown_table
    from xv15gym.rl.policy import SHIPPED, MLPPolicy

    try:
        policy = MLPPolicy.load(SHIPPED if args.policy == "shipped" else args.policy)
    except DataError as exc:
        print(f"xv15 evaluate: {exc}", file=sys.stderr)
        return 2
    if args.episodes < 1:
        print("xv15 evaluate: --episodes must be at least 1", file=sys.stderr)
        return 2
    kw = _env_kwargs(args)
    try:
        summaries, flown, params = compare(policy, args.episodes, args.seed, kw)
    except (TypeError, ValueError) as exc:
        print(f"xv15 evaluate: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table = markdown_table(summaries)
    rec = {
        "policy": str(SHIPPED if args.policy == "shipped" else args.policy),
        "env_id": policy.env_id,
        "env_kwargs": {**policy.env_kwargs, **kw},
        "episodes": args.episodes,
        "seed": args.seed,
        "results": summaries,
    }
    (out / "evaluation.json").write_text(json.dumps(rec, indent=1) + "\n")
    (out / "evaluation.md").write_text(table + "\n")
    files = [str(out / "evaluation.json"), str(out / "evaluation.md")]
    metric = (
        "position_error_m"
        if "position_error_m" in next(iter(flown.values())).metric_means
        else None
    )
    if metric is None:
        metric = sorted(next(iter(flown.values())).metric_means)[0]
    try:
        files.append(str(figure(flown, params, out / "evaluation.png", metric)))
    except ImportError:
        pass
    rec["files"] = files
    if args.json:
        print(json.dumps(rec, indent=1))
    else:
        print(table)
        print("files: " + ", ".join(files))
    return 0


def _compilation_cache(cmd: str) -> None:
    """Persistent XLA compilation cache for the command line tools (the library leaves JAX's
    configuration to its user): the trim's JAX Jacobians and the jitted step compile once per
    machine instead of once per run (``xv15 design``: the first trim takes about a minute cold).
    Off for ``bench`` (it measures compile time) and with XV15_JAX_CACHE=0; the folder is
    XV15_JAX_CACHE_DIR or $XDG_CACHE_HOME/xv15gym/jax (default ~/.cache). A folder that cannot
    be created leaves the cache off."""
    import os

    if cmd == "bench" or os.environ.get("XV15_JAX_CACHE", "1") == "0":
        return
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    folder = Path(os.environ.get("XV15_JAX_CACHE_DIR") or Path(base) / "xv15gym" / "jax")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return
    import jax

    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def build_parser() -> argparse.ArgumentParser:
    """The ``xv15`` parser with every subcommand (also read by the README's test)."""
    ap = argparse.ArgumentParser(
        prog="xv15", description="XV-15 tilt-rotor flight model (NASA GTRS) in JAX"
    )
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("trim", help="trim at flight conditions (CasADi on the JAX model)")
    _condition_args(t)
    t.add_argument("--json", action="store_true")
    t.add_argument("--corridor", action="store_true", help="sweep the conversion corridor")
    t.add_argument(
        "--library",
        action="store_true",
        help="regenerate the shipped trim library (xv15gym/data/trim_library.json) from "
        "control_design/data/trim_library.toml; files left untouched when already current",
    )
    t.add_argument(
        "--free-nacelle",
        action="store_true",
        help="nacelle angle as an unknown: IPOPT minimises engine power (start: --nacelle-deg)",
    )
    t.add_argument("--out", default="out/corridor", help="folder for --corridor table and figure")
    t.set_defaults(func=cmd_trim)
    li = sub.add_parser("linearize", help="linear model and modes at a trim")
    _condition_args(li)
    li.add_argument("--json", action="store_true")
    li.set_defaults(func=cmd_linearize)
    b = sub.add_parser(
        "bench", help="benchmarks (single, batched, compile, trim, JSBSim yardstick)"
    )
    b.add_argument("--json", action="store_true")
    b.add_argument("--quick", action="store_true", help="finish within about a minute")
    b.add_argument(
        "--markdown", action="store_true", help="print the figures as one table with the targets"
    )
    b.add_argument(
        "--readme",
        metavar="PATH",
        help="write that table into PATH (README.md) between its bench markers",
    )
    b.add_argument("--save-json", metavar="FILE", help="also save the run's figures as JSON")
    b.add_argument(
        "--from-json", metavar="FILE", help="render a saved run instead of measuring again"
    )
    b.set_defaults(func=cmd_bench)
    s = sub.add_parser("sim", help="headless demo: hover trim, 30 s with a thrust-lever step")
    s.add_argument("--out", default="out/sim")
    s.add_argument("--duration", type=_finite, default=30.0)
    s.add_argument(
        "--collective-step", type=_finite, default=0.05, help="thrust-lever step (0..1 scale)"
    )
    s.add_argument("--step-time", type=_finite, default=5.0)
    s.add_argument("--altitude-ft", type=_finite, default=500.0)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument(
        "--real-blades",
        action="store_true",
        help="load the rotors on their three real blades (3/rev loads) at 10 ms physics steps, "
        "instead of the default revolution average at 20 ms (slower; see xv15 bench)",
    )
    s.set_defaults(func=cmd_sim)
    de = sub.add_parser(
        "design",
        help="trim, linearise and design the SAS/SCAS gain schedule; write the gain table",
    )
    de.add_argument("--report", default=None, help="write the handling-qualities report here")
    de.add_argument(
        "--check",
        action="store_true",
        help="regenerate in a temporary folder and compare with the committed table",
    )
    de.add_argument("--quiet", action="store_true", help="no progress bar")
    de.set_defaults(func=cmd_design)
    dm = sub.add_parser(
        "demo",
        help="the complete flight: take-off, conversion, airplane mode, reconversion, landing",
    )
    dm.add_argument("--out", default="out/demo", help="folder for the log and figures")
    dm.add_argument("--view", action="store_true", help="replay in a window (needs a display)")
    dm.add_argument(
        "--no-compare", action="store_true", help="skip the second flight with the SAS only"
    )
    dm.add_argument("--sas-only", action="store_true", help="fly the main flight SCAS off")
    dm.set_defaults(func=cmd_demo)
    tr = sub.add_parser(
        "train", help="train PPO on an environment (rejax, JAX-native; or stable-baselines3)"
    )
    tr.add_argument("--env", default="XV15-Helo-v0", help="environment id (default %(default)s)")
    tr.add_argument(
        "--trainer",
        choices=["jax", "sb3"],
        default="jax",
        help="jax: rejax PPO, the whole loop jitted; sb3: stable-baselines3 PPO on the batched "
        "adapter (default %(default)s)",
    )
    tr.add_argument(
        "--timesteps", type=int, default=10_000_000, help="env steps (default %(default)s)"
    )
    tr.add_argument(
        "--num-envs", type=int, default=None, help="aircraft in parallel (jax 256, sb3 64)"
    )
    tr.add_argument("--seed", type=int, default=0, help="training seed (default %(default)s)")
    tr.add_argument("--turbulence", default=None, help="env turbulence: none/light/moderate/severe")
    tr.add_argument("--action-repeat", type=int, default=None, help="model steps per env step")
    tr.add_argument("--env-kwargs", default=None, help="further env keywords as a JSON object")
    tr.add_argument("--out", default="out/train", help="folder for the policy, logs, curve")
    tr.add_argument("--quiet", action="store_true", help="no progress bar")
    tr.set_defaults(func=cmd_train)
    ev = sub.add_parser(
        "evaluate", help="seeded episodes of a policy against zero, random and classical pilots"
    )
    ev.add_argument(
        "--policy", default="shipped", help="policy path (<name>.npz/.json) or 'shipped'"
    )
    ev.add_argument("--episodes", type=int, default=100, help="episodes (default %(default)s)")
    ev.add_argument("--seed", type=int, default=0, help="evaluation seed (default %(default)s)")
    ev.add_argument("--turbulence", default=None, help="override the policy's env turbulence")
    ev.add_argument("--action-repeat", type=int, default=None, help=argparse.SUPPRESS)
    ev.add_argument("--env-kwargs", default=None, help="env keywords over the policy's (JSON)")
    ev.add_argument("--out", default="out/evaluate", help="folder for the table and figure")
    ev.add_argument("--json", action="store_true", help="print the results as JSON")
    ev.set_defaults(func=cmd_evaluate)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _compilation_cache(args.cmd)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
