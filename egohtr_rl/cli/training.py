"""Training: one expert (``train TASK``), a queue of tasks (``train TASK...``) and the ablation sweeps (``ablate``)."""

from __future__ import annotations

import math
from pathlib import Path

from egohtr_rl.cli.args import number, number_list, set_overrides
from egohtr_rl.errors import InputError
from egohtr_rl.outputs import check_output_dir


def add_train(sub) -> None:
    p = sub.add_parser("train", help="train each task's expert (MJX + brax PPO); resumes; several tasks form one queue")
    p.add_argument(
        "tasks",
        type=Path,
        nargs="+",
        metavar="TASK",
        help="task files (tasks/*.toml); several: one queue, one run each",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="one task: its run directory (default runs/<task name>); a queue: the directory of its runs and "
        "results (default runs/suite)",
    )
    p.add_argument("--smoke", action="store_true", help="a tiny CPU run: compile everything, a few updates")
    add_cpu_option(p)
    p.add_argument(
        "--steps", type=number(1, integer=True), default=None, help="total env steps (overrides ppo.num_timesteps)"
    )
    p.add_argument(
        "--num-envs", type=number(1, integer=True), default=None, help="parallel envs (overrides ppo.num_envs)"
    )
    p.add_argument(
        "--init-from",
        type=Path,
        default=None,
        metavar="CHECKPOINT",
        help="a new run starts from this checkpoint (step_*.msgpack of networks of the same shapes) under its own "
        "task options: a fine-tune of another run's policy (a run with a checkpoint of its own resumes instead)",
    )
    add_queue_options(p, "task", "queue: ", default_runs_per_device=None, store_example="docs/results/suite")
    p.set_defaults(func=cmd_train)


def add_cpu_option(p) -> None:
    p.add_argument(
        "--cpu",
        action="store_true",
        help="train on this machine's CPU cores: MuJoCo's C physics (env.physics = 'native') and a CPU-sized "
        "batch, networks and evaluation (train/presets.py: CPU)",
    )


def task_overrides(args) -> dict:
    """Task-option overrides of a train/ablate command: the CPU preset, the smoke preset, then each ``--set``."""
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.train.presets import CPU, SMOKE, merge

    threads = run_threads(args)
    presets = merge(CPU if args.cpu else {}, SMOKE if args.smoke else {})
    presets = merge(presets, {} if threads is None else {"env": {"native_threads": threads}})
    return merge(presets, set_overrides(args.set))


def cmd_train(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.train.config import load_run_config

    check_cluster_flags(args)
    overrides = task_overrides(args)
    ppo = overrides.setdefault("ppo", {})
    if args.steps is not None:
        ppo["num_timesteps"] = args.steps
    if args.num_envs is not None:
        ppo["num_envs"] = args.num_envs
    cfgs = [load_run_config(task, overrides, "--set") for task in args.tasks]  # every file checked before anything runs
    budget_s = None if args.time_budget_min is None else 60.0 * args.time_budget_min
    if len(cfgs) > 1 or args.runs_per_device is not None or args.ray_address is not None or args.store is not None:
        return train_queue(args, cfgs, overrides, budget_s)
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.train.run import train

    cfg = cfgs[0]
    run_dir = args.out or Path("runs") / (cfg.task.name + ("_smoke" if args.smoke else ""))
    check_output_dir(run_dir, "--out")
    final = train(cfg, run_dir, time_budget_s=budget_s, init_from=args.init_from)
    print(summary_line(run_dir, final))
    return 0


# The training summary, in this order whether the run is fresh or resumed: (key, label, format)
SUMMARY_KEYS = (
    ("env_steps", "env steps", "{:,.0f}"),
    ("success_rate", "SR (first frame, noisy starts)", "{:.1%}"),
    ("success_rate_all_bins", "SR (every bin)", "{:.1%}"),
    ("success_noise_free", "noise-free episode succeeded", "{:.0f}"),
    ("body_pos_error_mm", "body error (mm)", "{:.0f}"),
    ("contact_agreement_pct", "contact agreement (%)", "{:.0f}"),
    ("mean_end_frame", "mean frame reached", "{:.0f}"),
    ("wall_s", "training wall-clock (s)", "{:.0f}"),
    ("steps_per_s", "env steps/s this session, compilation included", "{:,.0f}"),
    ("interval_steps_per_s", "env steps/s over the last interval", "{:,.0f}"),
)


def summary_line(run_dir: Path, final: dict) -> str:
    """``run DIR: label value, ...`` over ``SUMMARY_KEYS`` (keys the run has not reported are left out)."""
    values = [
        f"{label} {fmt.format(final[key])}"
        for key, label, fmt in SUMMARY_KEYS
        if isinstance(final.get(key), (int, float))
    ]
    return f"run {run_dir}: " + ", ".join(values)


def train_queue(args, cfgs, overrides: dict, budget_s: float | None) -> int:
    """One run per task in ``args.out``; a finished run is skipped, a killed one resumes; the summary
    is rewritten as each run ends."""
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.runner.queue import run_with_results
    from egohtr_rl.runner.spec import RunSpec
    from egohtr_rl.runner.store import ResultStore
    from egohtr_rl.suite.summary import SUMMARY_FILES, write_summary

    seen: dict[str, Path] = {}
    for task, cfg in zip(args.tasks, cfgs):
        if cfg.task.name in seen:
            raise InputError(
                task,
                "name",
                f"task name {cfg.task.name!r} is also the name of {seen[cfg.task.name]}: each run needs its own",
            )
        seen[cfg.task.name] = task
    out = args.out or Path("runs") / ("suite_smoke" if args.smoke else "suite")
    check_output_dir(out, "--out")
    if args.store is not None:
        check_output_dir(args.store, "--store")
    cluster = connect_cluster(args)
    runs = [
        RunSpec(
            cfg.task.name,
            cfg.ppo.seed,
            str(task.resolve()),
            overrides,
            time_budget_s=budget_s,
            run_name=cfg.task.name,
            init_from=None if getattr(args, "init_from", None) is None else str(args.init_from.resolve()),
        )
        for task, cfg in zip(args.tasks, cfgs)
    ]
    out.mkdir(parents=True, exist_ok=True)
    store = None if args.store is None else ResultStore(args.store)

    def summarize(rows: dict) -> None:  # the table (and the store's) as each run ends
        if store:
            write_summary(store.root, runs, rows)
        write_summary(out, runs, rows)

    run_with_results(runs, out, store, summarize, args.runs_per_device or 1, cluster, noun="tasks")
    print(f"wrote {', '.join(str(out / n) for n in SUMMARY_FILES)}")
    print((out / "results.md").read_text())
    return 0


def run_threads(args) -> int | None:
    """Each run's ``env.native_threads``: its ``--cpus-per-run`` share rounded up; on a cluster without
    it, the one CPU Ray reserves per run; else None (the cores the run's process may use)."""
    if args.cpus_per_run is not None:
        return max(1, math.ceil(args.cpus_per_run))
    return 1 if args.ray_address is not None else None


def check_cluster_flags(args) -> None:
    """The cluster-only options need ``--ray-address``; ``--runs-per-device`` is local only."""
    cluster_only = {"--gpus-per-run": args.gpus_per_run, "--max-retries": args.max_retries}
    if args.ray_address is None:
        for flag, value in cluster_only.items():
            if value is not None:
                raise InputError(None, flag, "only with --ray-address (locally, --runs-per-device packs runs)")
        return
    if args.runs_per_device not in (None, 1):
        raise InputError(None, "--runs-per-device", "is local; on a cluster --gpus-per-run 0.25 packs 4 runs per GPU")
    gpus = args.gpus_per_run
    if gpus is not None and gpus > 1 and gpus != int(gpus):
        raise InputError(None, "--gpus-per-run", f"expected a fraction up to 1 or a whole number, got {gpus:g}")


def connect_cluster(args):
    """The Ray cluster of ``--ray-address`` (None without it; its options checked by
    ``check_cluster_flags`` first), checked to hold a run before anything is written."""
    if args.ray_address is None:
        return None
    # lazy: Ray only for a cluster
    from egohtr_rl.runner.cluster import RayOptions, connect

    options = RayOptions(
        args.ray_address,
        args.gpus_per_run,
        1.0 if args.cpus_per_run is None else args.cpus_per_run,
        3 if args.max_retries is None else args.max_retries,
    )
    return connect(options)


def add_queue_options(p, unit: str, prefix: str, default_runs_per_device: int | None, store_example: str) -> None:
    """The options ``train TASK...`` and ``ablate`` share: task overrides, the per-run budget, where
    runs go and the result store (``unit``: what one run is called; ``prefix``: a help-text lead)."""
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="override a task option")
    p.add_argument(
        "--time-budget-min",
        type=number(0, unit="minutes"),
        default=None,
        metavar="MIN",
        help=f"per {unit}: start no new iteration after MIN minutes of training wall-clock (compilation "
        "included), summed over resumes",
    )
    p.add_argument(
        "--runs-per-device",
        type=number(1, integer=True),
        default=default_runs_per_device,
        help=f"{prefix}runs trained at once on each visible GPU (packs small runs)"
        + ("" if default_runs_per_device else "; default 1"),
    )
    p.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDR",
        help=f"{prefix}one Ray task per {unit} on this existing cluster (e.g. HEAD_IP:6379, or auto); --out must be "
        "on a path every node mounts",
    )
    p.add_argument(
        "--gpus-per-run",
        type=number(0, unit="GPUs"),
        default=None,
        metavar="G",
        help="with --ray-address: GPUs per run, a fraction packs runs (0.25: four per GPU); default 1 when the "
        "cluster has GPUs, else 0",
    )
    p.add_argument(
        "--cpus-per-run",
        type=number(0, unit="CPUs"),
        default=None,
        metavar="C",
        help="CPU threads of each run's native physics (env.native_threads, C rounded up); with --ray-address "
        "also the CPUs Ray reserves per run (default 1 there)",
    )
    p.add_argument(
        "--max-retries",
        type=number(0, integer=True),
        default=None,
        metavar="N",
        help="with --ray-address: retries of a run whose worker or node died, each resuming from its latest "
        "checkpoint; default 3",
    )
    p.add_argument(
        "--store",
        type=Path,
        default=None,
        metavar="DIR",
        help=f"{prefix}keep each finished {unit}'s row and curve here (e.g. {store_example}) and skip those "
        "already in it",
    )


def add_ablate(sub) -> None:
    p = sub.add_parser("ablate", help="sweeps: root-position noise, contact reward")
    kinds = p.add_subparsers(dest="ablation", required=True)
    for name, helptext in (
        ("root-noise", "train on references with root-position noise"),
        ("contact-reward", "pi_0 (tracking only) vs pi_1 (+ contact reward)"),
    ):
        q = kinds.add_parser(name, help=helptext)
        q.add_argument("--task", type=Path, required=True, help="task file (tasks/*.toml)")
        q.add_argument("--seeds", type=number(1, integer=True), default=5, help="seeds per arm")
        q.add_argument("--out", type=Path, default=None, help="sweep directory (default runs/<task>_<ablation>)")
        q.add_argument(
            "--steps",
            type=number(1, integer=True),
            default=None,
            help="env steps per run (default: the task's ppo.num_timesteps)",
        )
        q.add_argument("--smoke", action="store_true", help="tiny CPU runs")
        add_cpu_option(q)
        add_queue_options(
            q,
            "run",
            "",
            default_runs_per_device=1,
            store_example="docs/results/ablations/NAME/TASK, one task per store",
        )
        if name == "root-noise":
            add_noise_options(q)
            q.add_argument(
                "--noise-velocities",
                choices=["clean", "recompute"],
                default="clean",
                help="the reference's body linear velocities: kept (the noise is a position error) or "
                "recomputed from the noisy positions by central differences",
            )
        q.set_defaults(func=cmd_ablate)
    b = kinds.add_parser(
        "bound",
        help="root noise: how far the terminations let a robot that tracks the clean clip exactly get on "
        "each noisy clip the sweep trains on (no training)",
    )
    b.add_argument("--task", type=Path, required=True, help="task file (tasks/*.toml)")
    b.add_argument("--seeds", type=number(1, integer=True), default=5, help="run seeds per sigma (their noise seeds)")
    b.add_argument("--out", type=Path, default=None, help="where the table goes (default runs/<task>_bound)")
    b.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="override a task option")
    add_noise_options(b)
    b.set_defaults(func=cmd_ablate_bound)
    c = kinds.add_parser("compare", help="the committed results beside the paper's: its table, its figure")
    c.add_argument("result", choices=list(COMPARE_ROOTS), help="which of the paper's two results")
    c.add_argument(
        "--root",
        type=Path,
        default=None,
        metavar="DIR",
        help="the folder of the per-task stores (default: docs/results/ablations/contact or root_noise)",
    )
    c.add_argument(
        "--contact",
        type=Path,
        default=None,
        metavar="DIR",
        help="root-noise: the contact-reward stores, whose pi1 runs are the sigma = 0 cells of a task "
        "that has none of its own (default: docs/results/ablations/contact when it exists)",
    )
    c.set_defaults(func=cmd_ablate_compare)
    p.set_defaults(func=cmd_ablate)


def add_noise_options(q) -> None:
    """The noise model of a root-noise sweep (and of ``ablate bound``, which scores its clips)."""
    q.add_argument(
        "--sigmas",
        type=number_list(0, unit="m"),
        default="0,0.025,0.05,0.1,0.2",
        help="comma-separated, metres",
    )
    q.add_argument("--noise", choices=["iid", "drift"], default="iid", help="i.i.d. per frame or a drifting offset")
    q.add_argument("--corr-time", type=number(0, lo_open=True, unit="s"), default=1.0, help="drift correlation time")


def cmd_ablate_bound(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.ablate.bound import bound_markdown, noise_bounds, write_bounds
    from egohtr_rl.ablate.sweeps import RootNoise
    from egohtr_rl.train.config import load_run_config

    cfg = load_run_config(args.task, set_overrides(args.set), "--set")
    out = args.out or Path("runs") / f"{cfg.task.name}_bound"
    check_output_dir(out, "--out")
    model = RootNoise(0.0, args.noise, args.corr_time)
    rows = noise_bounds(cfg.task, cfg.env.terminations, model, args.sigmas, args.seeds)
    for path in write_bounds(out, rows, model):
        print(f"wrote {path}")
    print(bound_markdown(rows, model))
    return 0


COMPARE_ROOTS = {"contact-reward": "contact", "root-noise": "root_noise"}  # under docs/results/ablations/


def cmd_ablate_compare(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.ablate.compare import write_contact_comparison, write_noise_comparison
    from egohtr_rl.project import project_root

    results = (project_root() or Path.cwd()) / "docs" / "results" / "ablations"
    root = args.root or results / COMPARE_ROOTS[args.result]
    if args.result == "contact-reward":
        paths = write_contact_comparison(root)
    else:
        contact = args.contact or (results / "contact" if (results / "contact").is_dir() else None)
        paths = write_noise_comparison(root, contact)
    for path in paths:
        print(f"wrote {path}")
    print(paths[0].read_text())
    return 0


def cmd_ablate(args) -> int:
    # lazy: the subcommand's own stack, imported once its arguments have been checked
    from egohtr_rl.ablate.results import write_results
    from egohtr_rl.ablate.sweeps import RootNoise, contact_reward_runs, root_noise_runs, write_noisy_references
    from egohtr_rl.runner.queue import run_with_results
    from egohtr_rl.runner.store import ResultStore
    from egohtr_rl.train.config import load_run_config

    check_cluster_flags(args)
    overrides = task_overrides(args)
    cfg = load_run_config(args.task, overrides, "--set")
    steps = args.steps or cfg.ppo.num_timesteps
    out = args.out or Path("runs") / f"{cfg.task.name}_{args.ablation}"
    check_output_dir(out, "--out")
    task = args.task.resolve()
    budget_s = None if args.time_budget_min is None else 60.0 * args.time_budget_min
    if args.store is not None:
        check_output_dir(args.store, "--store")
        # an ablation's run names are its arms and seeds, not its task: two tasks in one store would
        # overwrite each other's rows and retrain them
        others = ResultStore(args.store).tasks() - {cfg.task.name}
        if others:
            raise InputError(
                None,
                "--store",
                f"{args.store} holds runs of task {', '.join(sorted(others))}; an ablation's store holds one "
                f"task's runs: give this one its own, e.g. {args.store / cfg.task.name}",
            )
    cluster = connect_cluster(args)
    if args.ablation == "root-noise":
        noise = RootNoise(0.0, args.noise, args.corr_time, args.noise_velocities)
        runs = root_noise_runs(task, out, args.sigmas, args.seeds, noise, overrides, steps, budget_s)
        title = f"root noise ({args.noise}, velocities {args.noise_velocities})"
    else:
        runs = contact_reward_runs(task, args.seeds, overrides, steps, budget_s)
        title = "contact reward"
    out.mkdir(parents=True, exist_ok=True)
    store = None if args.store is None else ResultStore(args.store)
    written: list[Path] = []

    def tables(rows: dict) -> None:  # the store's tables grow as each run ends: nothing is lost with the machine
        results = [rows[r.name] for r in runs if r.name in rows]
        if store:
            write_results(store.root, results, title)
        written[:] = write_results(out, results, title)

    run_with_results(runs, out, store, tables, args.runs_per_device, cluster, prepare=write_noisy_references)
    for path in written:
        print(f"wrote {path}")
    print((out / "results.md").read_text())
    return 0
