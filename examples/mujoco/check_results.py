#!/usr/bin/python3
"""Checks the returns table of docs/results.md against the metrics CSVs it is made from.

Every row of the table "Returns at 100k steps" names a task and a run ("cpu, seed 1");
its numbers are recomputed from docs/results/<task>-<preset>-s<seed>.csv with
plot_curves.py's reader: the steps trained, the last evaluation of each policy (mean ±
standard deviation over its episodes), the best evaluation of each (and its step), and
the published BMPC and TD-MPC2 means at 100k. Prints the rows checked; exits 1 naming
each cell that disagrees.

    check_results.py docs/results.md docs/results
"""

import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_curves import PUBLISHED, read_run  # noqa: E402

HEADING = "## Returns at 100k steps"


def table_rows(markdown):
    """The cells of each data row of the table under HEADING."""
    text = markdown.split(HEADING, 1)[1]
    rows = []
    for line in text.splitlines()[1:]:
        if line.startswith("## "):
            break
        if line.startswith("|") and not line.startswith("|---"):
            rows.append([c.strip().replace("**", "") for c in line.strip().strip("|").split("|")])
    if len(rows) < 2:
        sys.exit(f"error: no table under '{HEADING}'")
    return rows[0], rows[1:]


def kilo(step):
    return f"{step // 1000}k"


def expected(task, run, csv_dir):
    """The row's cells, recomputed from the run's CSV."""
    m = re.fullmatch(r"(\w+), seed (\d+)", run)
    if not m:
        sys.exit(f"error: run '{run}' is not '<preset>, seed <n>'")
    path = os.path.join(csv_dir, f"{task}-{m.group(1)}-s{m.group(2)}.csv")
    if not os.path.exists(path):
        sys.exit(f"error: {path} (the CSV of {task}, {run}) is missing")
    _, _, steps, mpc, policy, _, extra = read_run(path)
    best_mpc = max(range(len(mpc)), key=lambda i: mpc[i])
    best_policy = max(range(len(policy)), key=lambda i: policy[i])
    return [
        task, run, f"{steps[-1]:,}",
        f"{mpc[-1]:.1f} ± {extra['mpc_std'][-1]:.1f}",
        f"{policy[-1]:.1f} ± {extra['policy_std'][-1]:.1f}",
        f"{mpc[best_mpc]:.1f} ({kilo(steps[best_mpc])})",
        f"{policy[best_policy]:.1f} ({kilo(steps[best_policy])})",
        f"{PUBLISHED[task]['BMPC'][0]:.1f}", f"{PUBLISHED[task]['TD-MPC2'][0]:.1f}",
    ]


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    with open(sys.argv[1]) as f:
        header, rows = table_rows(f.read())
    wrong = 0
    for cells in rows:
        want = expected(cells[0], cells[1], sys.argv[2])
        if len(cells) != len(want):
            sys.exit(f"error: the row of {cells[0]} has {len(cells)} cells, not {len(want)}")
        for name, have, should in zip(header, cells, want):
            if have != should:
                print(f"{cells[0]}, {cells[1]}: '{name}' reads '{have}', the CSV gives '{should}'")
                wrong += 1
        print(f"checked {cells[0]} ({cells[1]}): " + " | ".join(want[2:]))
    if wrong:
        sys.exit(1)
    print(f"all {len(rows)} rows agree with their CSVs")


if __name__ == "__main__":
    main()
