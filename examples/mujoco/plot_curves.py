#!/usr/bin/python3
"""Plots BMPC learning curves from bmpc-train metrics.csv files.

Draws the evaluation return of the MPC policy and of the network policy against agent
steps, one colour per run, and the published BMPC and TD-MPC2 returns of the same task
at every 100k steps up to the plot's right end (Wang et al., ICLR 2025, repository results
file data_dmc_all_1M.json) as reference markers. Runs of the same task and recipe (seeds)
are aggregated: the mean across seeds with its 95 % confidence band (Student's t) at
the steps every seed has reached, with each seed as a thin line; a table of the final
means with their intervals is printed.

    plot_curves.py RUN_DIR_OR_CSV [...] --out curves.png [--task NAME] [--max-steps N]
                   [--gap gap.png] [--markdown table.md [--along STEP,STEP...]]

--gap draws the paper's central comparison: the network policy's return minus the
planner's at every evaluation, per run, coloured by recipe (BMPC's network policy is
meant to stay close to its planner, TD-MPC2's to lag). --markdown writes the results
table of docs/results.md (results_cells: one row per task, recipe and preset) and the
wall time and rate of every run; --along adds the table along the curves (curve_cells:
each policy's return, the gap and the published means at the steps given, where every
seed of a row has evaluated).

Uses Debian's python3-matplotlib; run it with /usr/bin/python3.
"""

import argparse
import csv
import os
import re
import sys
import tomllib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# Mean evaluation returns (0-1000) at 0, 100k, ..., 1M agent steps (PUBLISHED_STEPS), the
# curves of the BMPC repository's results file, rounded to 0.1.
PUBLISHED_STEPS = tuple(range(0, 1_000_001, 100_000))
PUBLISHED = {
    "pendulum-swingup": {
        "BMPC": (2.3, 794.7, 841.4, 839.1, 854.7, 845.2, 854.5, 847.2, 821.7, 848.2, 801.3),
        "TD-MPC2": (0.3, 611.6, 805.8, 805.0, 849.1, 835.6, 851.2, 849.0, 824.3, 840.8, 845.9),
    },
    "cartpole-balance": {
        "BMPC": (289.5, 943.2, 992.5, 990.9, 990.7, 995.2, 984.7, 985.3, 992.0, 997.0, 995.3),
        "TD-MPC2": (249.3, 993.1, 996.5, 995.9, 996.5, 997.5, 995.5, 993.6, 994.3, 998.4, 993.7),
    },
    "cartpole-swingup": {
        "BMPC": (104.4, 770.1, 875.5, 877.9, 877.1, 874.4, 878.9, 880.2, 881.3, 874.3, 878.2),
        "TD-MPC2": (9.0, 864.4, 873.6, 880.2, 880.1, 881.2, 879.1, 880.7, 881.9, 881.1, 881.7),
    },
    "acrobot-swingup": {
        "BMPC": (4.6, 203.8, 242.3, 384.7, 418.2, 393.8, 441.1, 469.9, 460.4, 503.7, 477.2),
        "TD-MPC2": (7.4, 290.4, 384.2, 495.7, 508.6, 482.8, 551.1, 517.1, 531.9, 623.4, 603.1),
    },
    "reacher-easy": {
        "BMPC": (52.4, 794.2, 960.6, 921.3, 938.1, 968.7, 961.9, 983.5, 925.5, 977.9, 982.9),
        "TD-MPC2": (85.1, 897.5, 927.0, 964.3, 964.8, 983.4, 964.4, 961.7, 975.1, 965.0, 983.8),
    },
    "reacher-hard": {
        "BMPC": (6.8, 648.7, 860.5, 895.3, 930.0, 928.4, 962.4, 966.0, 955.3, 964.9, 971.8),
        "TD-MPC2": (9.5, 587.4, 894.2, 947.7, 954.3, 937.6, 976.2, 957.4, 975.0, 938.4, 979.7),
    },
    "finger-spin": {
        "BMPC": (0.0, 943.5, 982.4, 982.2, 984.4, 985.2, 985.1, 983.8, 965.4, 984.4, 984.1),
        "TD-MPC2": (0.0, 966.8, 984.2, 983.6, 987.2, 984.8, 966.6, 986.6, 987.1, 983.8, 986.4),
    },
    "cup-catch": {
        "BMPC": (74.1, 939.0, 980.9, 981.4, 984.0, 982.0, 980.6, 980.2, 981.5, 982.6, 982.6),
        "TD-MPC2": (55.7, 979.6, 979.4, 981.9, 981.1, 983.0, 983.6, 980.4, 981.1, 982.3, 983.2),
    },
    "cheetah-run": {
        "BMPC": (8.4, 506.0, 611.4, 724.1, 791.8, 824.0, 819.3, 871.4, 869.1, 880.8, 892.6),
        "TD-MPC2": (6.0, 566.4, 623.5, 762.5, 806.8, 804.2, 841.7, 869.3, 854.5, 858.5, 878.1),
    },
    "walker-stand": {
        "BMPC": (120.5, 976.4, 980.6, 986.8, 989.1, 991.3, 986.9, 991.7, 993.6, 988.3, 991.5),
        "TD-MPC2": (128.6, 914.9, 985.3, 988.4, 992.0, 988.9, 992.2, 990.3, 991.7, 989.6, 990.2),
    },
    "walker-walk": {
        "BMPC": (31.2, 961.9, 973.2, 977.1, 975.9, 977.8, 980.5, 978.7, 983.9, 979.0, 981.9),
        "TD-MPC2": (25.8, 969.4, 971.7, 971.2, 980.1, 978.4, 980.7, 980.3, 981.3, 979.8, 978.5),
    },
    "walker-run": {
        "BMPC": (22.9, 751.2, 809.1, 826.7, 834.5, 839.4, 847.9, 848.3, 854.8, 853.8, 856.8),
        "TD-MPC2": (21.7, 740.6, 809.3, 814.1, 830.4, 836.4, 841.0, 842.2, 847.4, 853.7, 852.7),
    },
    "hopper-stand": {
        "BMPC": (2.1, 212.7, 872.0, 907.6, 923.5, 914.6, 947.1, 895.0, 953.7, 952.0, 955.3),
        "TD-MPC2": (3.1, 113.9, 686.3, 785.4, 834.7, 915.4, 934.7, 901.9, 923.1, 942.7, 942.7),
    },
    "hopper-hop": {
        "BMPC": (0.0, 58.5, 233.7, 340.5, 397.4, 428.4, 460.8, 443.7, 475.1, 480.4, 485.4),
        "TD-MPC2": (0.2, 22.9, 235.2, 322.4, 349.6, 371.5, 378.6, 396.9, 423.4, 432.2, 443.3),
    },
    "humanoid-stand": {
        "BMPC": (4.9, 5.6, 42.9, 321.0, 703.4, 794.5, 878.0, 911.5, 925.6, 928.4, 931.0),
        "TD-MPC2": (4.4, 5.6, 7.9, 111.1, 227.2, 267.2, 502.3, 571.8, 604.8, 715.7, 788.9),
    },
    "humanoid-walk": {
        "BMPC": (1.1, 1.1, 3.9, 264.0, 486.0, 673.4, 823.6, 905.9, 921.4, 924.6, 917.4),
        "TD-MPC2": (0.8, 1.3, 1.5, 24.7, 236.1, 401.3, 488.1, 579.0, 671.8, 705.0, 772.1),
    },
    "humanoid-run": {
        "BMPC": (0.8, 0.9, 1.3, 58.6, 130.2, 187.0, 245.8, 318.9, 368.9, 404.3, 428.9),
        "TD-MPC2": (0.7, 1.0, 1.1, 40.4, 38.0, 90.5, 105.2, 156.7, 176.2, 202.6, 226.1),
    },
}

# Student's t 0.975 quantiles for 1-30 degrees of freedom (as bmpc/math/statistics.hpp).
T975 = (12.7062047, 4.3026527, 3.1824463, 2.7764451, 2.5705818, 2.4469119, 2.3646243, 2.3060041, 2.2621572,
        2.2281389, 2.2009852, 2.1788128, 2.1603687, 2.1447867, 2.1314495, 2.1199053, 2.1098156, 2.1009220,
        2.0930241, 2.0859634, 2.0796138, 2.0738731, 2.0686576, 2.0638986, 2.0595386, 2.0555294, 2.0518305,
        2.0484071, 2.0452296, 2.0422725)


def mean_ci(values):
    """Mean and 95 % confidence interval (low, high) of the mean of `values`."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, mean, mean
    std = (sum((v - mean) ** 2 for v in values) / (n - 1)) ** 0.5
    z, df = 1.959963984540054, n - 1
    t = T975[df - 1] if df <= 30 else (z + z * (z * z + 1) / (4 * df) + z * ((5 * z * z + 16) * z * z + 3) / (96 * df * df))
    half = t * std / n ** 0.5
    return mean, mean - half, mean + half


def read_run(path):
    """Returns (label, task, steps, mpc, policy, recipe, extra) of one run folder or metrics.csv;
    extra holds the evaluation stds, the wall time, the last step, the processes, the
    preset and the seed."""
    csv_path = os.path.join(path, "metrics.csv") if os.path.isdir(path) else path
    folder = os.path.dirname(os.path.abspath(csv_path))
    # A run folder's name, or a copied CSV's stem (docs/results/<task>-<recipe>-<preset>-s<seed>.csv).
    stem = os.path.splitext(os.path.basename(csv_path))[0]
    label = os.path.basename(folder) if stem == "metrics" else stem
    task, recipe, seed = None, "bmpc", None
    # The run's config.toml, or a copy beside a copied CSV (<stem>.toml).
    config = os.path.join(folder, "config.toml" if stem == "metrics" else stem + ".toml")
    if os.path.exists(config):
        with open(config, "rb") as f:
            settings = tomllib.load(f)
        task = settings.get("trainer", {}).get("task") or None
        recipe = settings.get("agent", {}).get("recipe", recipe)
        seed = settings.get("agent", {}).get("seed")
    steps, mpc, policy = [], [], []
    # processes: (first step, last step, wall seconds) of each process of a resumed run.
    extra = {"mpc_std": [], "policy_std": [], "wall_s": 0.0, "last_step": 0, "processes": []}
    number = lambda v: float(v) if v else float("nan")  # noqa: E731
    process_wall = 0.0
    with open(csv_path, newline="") as f:
        for row in csv.DictReader(f):
            # Wall time adds up over the processes of a resumed run (each restarts wall_s at 0).
            if row.get("wall_s"):
                wall = float(row["wall_s"])
                if wall < process_wall or not extra["processes"]:
                    extra["processes"].append([extra["last_step"], extra["last_step"], 0.0])
                process_wall = wall
                extra["processes"][-1][1:] = [int(row["step"]), wall]
            extra["last_step"] = int(row["step"])
            if row["kind"] != "eval":
                continue
            steps.append(int(row["step"]))
            mpc.append(float(row["eval_mpc_mean"]))
            policy.append(number(row["eval_policy_mean"]))
            extra["mpc_std"].append(number(row["eval_mpc_std"]))
            extra["policy_std"].append(number(row["eval_policy_std"]))
    extra["wall_s"] = sum(wall for *_, wall in extra["processes"])
    if not steps:
        sys.exit(f"error: {csv_path} has no evaluation rows")
    if task is None:  # no configuration: a task name at the start of the label
        task = max((t for t in PUBLISHED if label.startswith(t)), key=len, default=None)
    # Folders and copies are named <task>-<recipe>-<preset>-s<seed> (bmpc-train --out, sweep.sh).
    named = re.search(r"-(\w+)-s(\d+)$", label)
    extra["preset"] = named.group(1) if named else "?"
    extra["seed"] = seed if seed is not None else int(named.group(2)) if named else 0
    return label, task, steps, mpc, policy, recipe, extra


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", help="bmpc-train output folders or metrics.csv files")
    parser.add_argument("--out", required=True, help="PNG file to write")
    parser.add_argument("--task", help="task for the reference points (default: from the run's config.toml)")
    parser.add_argument("--max-steps", type=int, help="right end of the step axis")
    parser.add_argument("--gap", help="PNG of the network policy's return minus the planner's at every evaluation")
    parser.add_argument("--markdown", help="write the results table as Markdown to this file")
    parser.add_argument("--along", type=lambda v: [int(s) for s in v.split(",")], default=[],
                        help="with --markdown, also the table along the curves at these steps (20000,50000,100000)")
    args = parser.parse_args()

    runs = [read_run(r) for r in args.runs]
    task = args.task or next((t for _, t, *_ in runs if t), None)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    groups = {}  # (task, recipe) -> runs, in the order given
    for run in runs:
        groups.setdefault((run[1], run[5]), []).append(run)
    # Runs without an evaluation step in common (parts of one run, say) are drawn alone.
    for key in list(groups):
        if len(groups[key]) > 1 and not set.intersection(*(set(m[2]) for m in groups[key])):
            for j, run in enumerate(groups.pop(key)):
                groups[(key[0], key[1], j)] = [run]
    table = []
    for i, ((group_task, recipe, *_), members) in enumerate(groups.items()):
        c = colours[i % len(colours)]
        if len(members) == 1:
            label, _, steps, mpc, policy, _, _ = members[0]
            ax.plot(steps, mpc, "-o", color=c, markersize=3, label=f"{label}: MPC policy")
            ax.plot(steps, policy, "--s", color=c, markersize=3, label=f"{label}: network policy")
            curves = {"MPC": [[v] for v in mpc], "network": [[v] for v in policy]}
            common = steps
        else:
            # The steps every seed has reached, and each policy's returns there across seeds.
            common = sorted(set.intersection(*(set(m[2]) for m in members)))
            curves = {}
            for name, column, style in (("MPC", 3, "-o"), ("network", 4, "--s")):
                at = [[m[column][m[2].index(s)] for m in members] for s in common]
                curves[name] = at
                stats = [mean_ci(v) for v in at]
                ax.plot(common, [m for m, _, _ in stats], style, color=c, markersize=3,
                        label=f"{group_task or 'run'} {recipe}, {len(members)} seeds: {name} policy (mean, 95% CI)")
                ax.fill_between(common, [lo for _, lo, _ in stats], [hi for _, _, hi in stats], color=c,
                                alpha=0.15 if name == "MPC" else 0.08, linewidth=0)
                for m in members:  # each seed, thin: with few seeds the band alone says little
                    ax.plot(m[2], m[column], style.rstrip("os"), color=c, linewidth=0.6, alpha=0.45)
        for name, at in curves.items():
            mean, lo, hi = mean_ci(at[-1])
            table.append((group_task or "?", recipe, name, len(members), common[-1], mean, lo, hi))
    print(f"{'task':<18} {'recipe':<8} {'policy':<8} {'seeds':>5} {'step':>7} {'mean':>7}  95% CI")
    for t, recipe, name, n, step, mean, lo, hi in table:
        print(f"{t:<18} {recipe:<8} {name:<8} {n:>5} {step:>7} {mean:>7.1f}  [{lo:.1f}, {hi:.1f}]")
    right = args.max_steps or max(max(r[2]) for r in runs)
    if task in PUBLISHED:
        for name, marker in (("BMPC", "*"), ("TD-MPC2", "D")):
            pts = [(s, v) for s, v in zip(PUBLISHED_STEPS, PUBLISHED[task][name]) if 0 < s <= max(right, 100_000)]
            ax.scatter([s for s, _ in pts], [v for _, v in pts], marker=marker, s=90, color="black",
                       facecolors="none" if name == "TD-MPC2" else "black", zorder=5,
                       label=f"published {name}")
        right = max(right, 100_000)
    ax.set_xlim(0, right * 1.03)
    ax.set_ylim(0, 1000)
    ax.set_xlabel("agent steps (action repeat 2)")
    ax.set_ylabel("evaluation return")
    ax.set_title(task or "BMPC")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")
    if args.gap:
        plot_gap(runs, args.gap)
    if args.markdown:
        write_markdown(groups, args.markdown, args.along)


def plot_gap(runs, out):
    """The network policy's return minus the MPC policy's at every evaluation: one panel
    per task, one line per run, coloured by recipe."""
    tasks = list(dict.fromkeys(task or label for label, task, *_ in runs))
    cols = min(len(tasks), 3)
    rows = (len(tasks) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 2.9 * rows + 0.5), sharey=True, squeeze=False)
    colours = {"bmpc": "tab:blue", "tdmpc2": "tab:red"}
    seen = set()
    for i, task in enumerate(tasks):
        ax = axes[i // cols][i % cols]
        for label, run_task, steps, mpc, policy, recipe, _ in runs:
            if (run_task or label) != task:
                continue
            ax.plot(steps, [p - m for m, p in zip(mpc, policy)], "-o", color=colours.get(recipe, "tab:gray"),
                    markersize=2.5, linewidth=1, alpha=0.8, label=recipe if recipe not in seen else None)
            seen.add(recipe)
        ax.axhline(0, color="black", linewidth=0.8)
        ax.set_title(task, fontsize=9)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
        ax.set_xlabel("agent steps", fontsize=8)
        if i % cols == 0:
            ax.set_ylabel("network − MPC return", fontsize=8)
    for j in range(len(tasks), rows * cols):
        axes[j // cols][j % cols].set_visible(False)
    fig.suptitle("How far the network policy is from its planner (one line per run)", fontsize=10)
    fig.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


TABLE_HEADER = ("task", "recipe", "preset", "seeds", "steps trained", "MPC, last", "network, last",
                "MPC, best", "network, best", "BMPC 100k", "TD-MPC2 100k")


def results_cells(members):
    """The cells of one row of the results table, for the runs (seeds) of one task, recipe
    and preset. One seed: the last evaluation as mean ± std over its episodes, and the best
    evaluation with its step. Several: at the steps every seed reached, the last evaluation
    as the mean across seeds [95 % interval], and the best of that mean with its step."""
    _, task, *_, recipe, extra = members[0]
    steps = sorted(set.intersection(*(set(m[2]) for m in members)))
    cells = [task, recipe, extra["preset"], ", ".join(str(m[6]["seed"]) for m in members), f"{steps[-1]:,}"]
    last, best = [], []
    for column, std_key in ((3, "mpc_std"), (4, "policy_std")):
        curve = [[m[column][m[2].index(s)] for m in members] for s in steps]
        if len(members) == 1:
            last.append(f"{curve[-1][0]:.1f} ± {members[0][6][std_key][-1]:.1f}")
        else:
            mean, lo, hi = mean_ci(curve[-1])
            last.append(f"{mean:.1f} [{lo:.1f}, {hi:.1f}]")
        means = [sum(v) / len(v) for v in curve]
        top = max(range(len(means)), key=lambda i: means[i])
        best.append(f"{means[top]:.1f} ({steps[top] // 1000}k)")
    return cells + last + best + [published_at(task, name, 100_000) for name in ("BMPC", "TD-MPC2")]


def published_at(task, name, step):
    """The published mean return of `name` (BMPC, TD-MPC2) on `task` at `step`, as a cell:
    "–" where the curve has no point there."""
    curve = PUBLISHED.get(task, {}).get(name)
    return f"{curve[PUBLISHED_STEPS.index(step)]:.1f}" if curve and step in PUBLISHED_STEPS else "–"


CURVE_HEADER = ("task", "recipe", "preset", "seeds", "step", "MPC", "network", "network − MPC",
                "BMPC published", "TD-MPC2 published")


def curve_cells(members, step):
    """The cells of one row of the table along the curves: the runs (seeds) of one task,
    recipe and preset at evaluation `step` (every seed must have evaluated there). Each
    policy's mean return (across seeds: the mean of the seeds' evaluation means), the
    network policy's minus the planner's, and the published means at that step."""
    _, task, *_, recipe, extra = members[0]
    missing = [m[0] for m in members if step not in m[2]]
    if missing:
        sys.exit(f"error: {', '.join(missing)} has no evaluation at step {step:,}")
    mpc, network = ([m[column][m[2].index(step)] for m in members] for column in (3, 4))
    mpc, network = sum(mpc) / len(mpc), sum(network) / len(network)
    cells = [task, recipe, extra["preset"], ", ".join(str(m[6]["seed"]) for m in members), f"{step:,}"]
    return cells + [f"{mpc:.1f}", f"{network:.1f}", f"{network - mpc:+.1f}"] + [
        published_at(task, name, step) for name in ("BMPC", "TD-MPC2")]


TIME_HEADER = ("run", "steps", "wall time", "steps/s", "processes", "steps/s of each process")


def time_cells(run):
    """The cells of one row of the time table: the run's wall time over all of its
    processes, its mean rate and the rate of each process."""
    label, *_, extra = run
    wall = extra["wall_s"]
    rate = f"{extra['last_step'] / wall:.1f}" if wall > 0 else "?"
    each = ", ".join(f"{(last - first) / w:.1f}" if w > 0 else "?" for first, last, w in extra["processes"])
    hours = f"{wall / 3600:.1f} h" if wall >= 3600 else f"{wall / 60:.1f} min"
    return [label, f"{extra['last_step']:,}", hours, rate, str(len(extra["processes"])), each]


def write_markdown(groups, out, along=()):
    """The results table, one row per task, recipe and preset, the time of every run, and
    with `along` (steps) the table along the curves at those steps, each recipe of a task
    beside the other."""
    rows = {}
    for members in groups.values():
        for m in members:  # groups are by task and recipe; rows also by preset
            rows.setdefault((m[1], m[5], m[6]["preset"]), []).append(m)
    lines = ["| " + " | ".join(TABLE_HEADER) + " |", "|" + "---|" * len(TABLE_HEADER)]
    for members in rows.values():
        members.sort(key=lambda m: m[6]["seed"])
        lines.append("| " + " | ".join(results_cells(members)) + " |")
    lines += ["", "| " + " | ".join(TIME_HEADER) + " |", "|" + "---|" * len(TIME_HEADER)]
    lines += ["| " + " | ".join(time_cells(m)) + " |" for members in rows.values() for m in members]
    if along:
        lines += ["", "| " + " | ".join(CURVE_HEADER) + " |", "|" + "---|" * len(CURVE_HEADER)]
        # Ordered by task, then step, then the rows' own order (the recipes as given).
        at = [(key[0], step, i, members) for i, (key, members) in enumerate(rows.items()) for step in along
              if all(step in m[2] for m in members)]
        lines += ["| " + " | ".join(curve_cells(members, step)) + " |"
                  for _, step, _, members in sorted(at, key=lambda a: a[:3])]
    with open(out, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
