#!/usr/bin/python3
"""Checks the returns table of docs/results.md against the metrics CSVs it is made from.

Every row of the table "Returns at 100k steps" names a task, recipe, preset and seeds
("1, 2"); its numbers are recomputed from docs/results/<task>-<recipe>-<preset>-s<seed>.csv
with plot_curves.py's reader and row maker (results_cells): the steps trained, the last
evaluation of each policy (one seed: mean ± standard deviation over its episodes;
several: the mean across seeds with its 95 % interval), the best evaluation of each (and
its step), and the published BMPC and TD-MPC2 means at 100k. Prints the rows checked;
exits 1 naming each cell that disagrees.

    check_results.py docs/results.md docs/results

The folder may also hold run folders (<task>-<recipe>-<preset>-s<seed>/metrics.csv).
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_curves import TABLE_HEADER, read_run, results_cells  # noqa: E402

HEADING = "## Returns at 100k steps"


def table_rows(markdown):
    """The cells of each data row of the first table under HEADING."""
    text = markdown.split(HEADING, 1)[1]
    rows = []
    for line in text.splitlines()[1:]:
        if line.startswith("#") or (rows and not line.startswith("|")):
            break  # the end of the section, or of its first table
        if line.startswith("|") and not line.startswith("|---"):
            rows.append([c.strip().replace("**", "") for c in line.strip().strip("|").split("|")])
    if len(rows) < 2:
        sys.exit(f"error: no table under '{HEADING}'")
    return rows[0], rows[1:]


def expected(cells, csv_dir):
    """The row's cells, recomputed from the CSVs of its seeds."""
    task, recipe, preset, seeds = cells[:4]
    members = []
    for seed in seeds.split(","):
        if not seed.strip().isdigit():
            sys.exit(f"error: the seeds of {task} read '{seeds}', not a list like '1, 2'")
        name = os.path.join(csv_dir, f"{task}-{recipe}-{preset}-s{seed.strip()}")
        # A copied CSV (docs/results/) or a run folder of bmpc-train or sweep.sh.
        path = next((p for p in (name + ".csv", os.path.join(name, "metrics.csv")) if os.path.exists(p)), None)
        if path is None:
            sys.exit(f"error: {name}.csv (the CSV of {task}, {recipe}, seed {seed.strip()}) is missing")
        members.append(read_run(path))
    return results_cells(members)


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    with open(sys.argv[1]) as f:
        header, rows = table_rows(f.read())
    if tuple(header) != TABLE_HEADER:
        sys.exit(f"error: the table's columns are {header}, not {list(TABLE_HEADER)}")
    wrong = 0
    for cells in rows:
        want = expected(cells, sys.argv[2])
        if len(cells) != len(want):
            sys.exit(f"error: the row of {cells[0]} has {len(cells)} cells, not {len(want)}")
        for name, have, should in zip(header, cells, want):
            if have != should:
                print(f"{', '.join(cells[:4])}: '{name}' reads '{have}', the CSVs give '{should}'")
                wrong += 1
        print(f"checked {', '.join(cells[:4])}: " + " | ".join(want[4:]))
    if wrong:
        sys.exit(1)
    print(f"all {len(rows)} rows agree with their CSVs")


if __name__ == "__main__":
    main()
