#!/usr/bin/python3
"""Checks the returns and time tables of docs/results.md against the metrics CSVs they are
made from.

Every row of the table "Returns at 100k steps" names a task, recipe, preset and seeds
("1, 2"); its numbers are recomputed from docs/results/<task>-<recipe>-<preset>-s<seed>.csv
with plot_curves.py's reader and row maker (results_cells): the steps trained, the last
evaluation of each policy (one seed: mean ± standard deviation over its episodes;
several: the mean across seeds with its 95 % interval), the best evaluation of each (and
its step), and the published BMPC and TD-MPC2 means at 100k. Every row of the first
table under "## Time" names a run (<task>-<recipe>-<preset>-s<seed>); its wall time and
rates are recomputed from the same CSV (time_cells). Every row of the table under "## Plans
in bf16" names a run; its precision (agent.precision of its <run>.toml, fp32 when it has
none), steps and last and best evaluations are recomputed the same way (a file without
that section has no such table). Every row of the table under "## Along the curves" names
a task, recipe, preset, seeds and an evaluation step of every seed; its returns there,
the network policy's minus the planner's and the published means at that step are
recomputed (curve_cells; a file without that section has no such table). Prints the
rows checked; exits 1 naming each cell that disagrees.

    check_results.py docs/results.md docs/results

The folder may also hold run folders (<task>-<recipe>-<preset>-s<seed>/metrics.csv).
"""

import os
import sys
import tomllib

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_curves import (CURVE_HEADER, TABLE_HEADER, TIME_HEADER, curve_cells, read_run,  # noqa: E402
                         results_cells, time_cells)

HEADING = "## Returns at 100k steps"
TIME_HEADING = "## Time"
BF16_HEADING = "## Plans in bf16"
CURVE_HEADING = "## Along the curves"
BF16_HEADER = ("run", "precision", "steps trained", "MPC, last", "network, last", "MPC, best", "network, best")


def table_rows(markdown, heading):
    """The cells of each data row of the first table under `heading`."""
    if heading not in markdown:
        sys.exit(f"error: no section '{heading}'")
    text = markdown.split(heading, 1)[1]
    rows = []
    for line in text.splitlines()[1:]:
        if line.startswith("#") or (rows and not line.startswith("|")):
            break  # the end of the section, or of its first table
        if line.startswith("|") and not line.startswith("|---"):
            rows.append([c.strip().replace("**", "") for c in line.strip().strip("|").split("|")])
    if len(rows) < 2:
        sys.exit(f"error: no table under '{heading}'")
    return rows[0], rows[1:]


def run_csv(csv_dir, name):
    """The metrics of run `name`: a copied CSV (docs/results/) or a run folder of
    bmpc-train or sweep.sh."""
    base = os.path.join(csv_dir, name)
    path = next((p for p in (base + ".csv", os.path.join(base, "metrics.csv")) if os.path.exists(p)), None)
    if path is None:
        sys.exit(f"error: {base}.csv (the CSV of {name}) is missing")
    return read_run(path)


def seed_runs(cells, csv_dir):
    """The runs of a row that starts with task, recipe, preset and seeds ("1, 2")."""
    task, recipe, preset, seeds = cells[:4]
    members = []
    for seed in seeds.split(","):
        if not seed.strip().isdigit():
            sys.exit(f"error: the seeds of {task} read '{seeds}', not a list like '1, 2'")
        members.append(run_csv(csv_dir, f"{task}-{recipe}-{preset}-s{seed.strip()}"))
    return members


def expected(cells, csv_dir):
    """The row's cells, recomputed from the CSVs of its seeds."""
    return results_cells(seed_runs(cells, csv_dir))


def along_cells(cells, csv_dir):
    """A row of the table along the curves, recomputed at its step."""
    step = cells[4].replace(",", "") if len(cells) > 4 else ""
    if not step.isdigit():
        sys.exit(f"error: the step of {', '.join(cells[:4])} reads '{step}', not a number of steps")
    return curve_cells(seed_runs(cells, csv_dir), int(step))


def precision_cells(csv_dir, name):
    """The cells of one row of the bf16 table: the run, its products' precision and its
    steps, last and best evaluations (as in the returns table)."""
    config = os.path.join(csv_dir, name + ".toml")
    precision = "fp32"
    if os.path.exists(config):
        with open(config, "rb") as f:
            precision = tomllib.load(f).get("agent", {}).get("precision", precision)
    cells = results_cells([run_csv(csv_dir, name)])
    return [name, precision] + cells[4:9]


def check(header, rows, columns, want_of, what):
    """Compares every row with the cells `want_of` recomputes; returns how many cells disagree (each is printed)."""
    if tuple(header) != columns:
        sys.exit(f"error: the {what} table's columns are {header}, not {list(columns)}")
    wrong = 0
    for cells in rows:
        want = want_of(cells)
        if len(cells) != len(want):
            sys.exit(f"error: the {what} row of {cells[0]} has {len(cells)} cells, not {len(want)}")
        for name, have, should in zip(header, cells, want):
            if have != should:
                print(f"{what}, {', '.join(cells[:4])}: '{name}' reads '{have}', the CSVs give '{should}'")
                wrong += 1
        print(f"checked {what} row {', '.join(cells[:4])}: " + " | ".join(want[4:]))
    return wrong


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    with open(sys.argv[1]) as f:
        markdown = f.read()
    header, rows = table_rows(markdown, HEADING)
    wrong = check(header, rows, TABLE_HEADER, lambda cells: expected(cells, sys.argv[2]), "returns")
    time_header, time_rows = table_rows(markdown, TIME_HEADING)
    wrong += check(time_header, time_rows, TIME_HEADER, lambda cells: time_cells(run_csv(sys.argv[2], cells[0])), "time")
    bf16_rows = []
    if BF16_HEADING in markdown:  # a sweep's table has none
        bf16_header, bf16_rows = table_rows(markdown, BF16_HEADING)
        wrong += check(bf16_header, bf16_rows, BF16_HEADER, lambda cells: precision_cells(sys.argv[2], cells[0]), "bf16")
    curve_rows = []
    if CURVE_HEADING in markdown:
        curve_header, curve_rows = table_rows(markdown, CURVE_HEADING)
        wrong += check(curve_header, curve_rows, CURVE_HEADER, lambda cells: along_cells(cells, sys.argv[2]), "curves")
    if wrong:
        sys.exit(1)
    print(f"all {len(rows)} rows agree with their CSVs, and all {len(time_rows)} rows of the time table"
          + (f", and all {len(bf16_rows)} of the bf16 table" if bf16_rows else "")
          + (f", and all {len(curve_rows)} along the curves" if curve_rows else ""))


if __name__ == "__main__":
    main()
