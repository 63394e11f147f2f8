"""Do the open protocol's verdicts depend on which ACORD policy serves? (``results/validity/
notes.md``).

Runs ``results/validity.md``'s open-protocol sweep (same controllers, shapes, users and
seeds) with the ``acord`` controller serving POLICY (a run directory or manifest) instead
of the shipped ``acord``, and prints the findings table beside the one the shipped policy
gives. The other controllers' episodes are the same jobs as the validity sweep's, so with
the validity store copied to STORE only the ACORD episodes run.

    cp out/validity/results.sqlite runs/validity-sensitivity.sqlite
    python docs/experiments/open_acord_sensitivity.py POLICY [STORE] [SEEDS]
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from acord_bench.evaluation.validity import CONTROLLERS, NEW_SHAPES, PAPER_SHAPES, findings_table
from acord_bench.scenarios.users import builtin_users
from acord_bench.sweep.engine import plan, run_sweep, select_rows
from acord_bench.sweep.store import ResultsStore


def main(policy: Path, store: Path, seeds: int) -> None:
    manifest = policy / "policy.json" if policy.is_dir() else policy
    jobs = list(plan(list(CONTROLLERS), list(PAPER_SHAPES + NEW_SHAPES),
                     list(builtin_users()), list(range(seeds)), protocols=["open"]))
    served = [dataclasses.replace(j, controller_kwargs={"policy": str(manifest)})
              if j.controller == "acord" else j for j in jobs]
    with ResultsStore(store) as st:
        tables = {}
        for name, chosen in (("shipped acord", jobs), (str(manifest), served)):
            run_sweep(chosen, st, workers=2)
            rows = [r for r in select_rows(st, chosen) if r.status == "ok"]
            tables[name] = findings_table(rows)
    for name, table in tables.items():
        print(f"\n### ACORD serving {name} (open protocol, {seeds} seeds)\n")
        print("\n".join(table))


if __name__ == "__main__":
    if not 2 <= len(sys.argv) <= 4:
        raise SystemExit(__doc__)
    main(Path(sys.argv[1]),
         Path(sys.argv[2]) if len(sys.argv) > 2 else Path("runs/validity-sensitivity.sqlite"),
         int(sys.argv[3]) if len(sys.argv) > 3 else 3)
