"""What the tracer's two rules buy an open ACORD policy trained without them
(``results/acord-open/notes.md``, session 14).

Serves one ``open`` ACORD manifest as it was trained, then with ``corner_hold`` and then
with ``corner_hold`` and ``settle_first`` set in a copy of its manifest (the weights are the
same file; :class:`~acord_bench.policies.serving.TracingRules`), on the 40 pairs of
``acord-bench unseen-report --protocol open`` (heart, house and the unseen shapes, five held
k each, the tracer at the style ACORD held). Prints the largest gap to the tracer per shape
and over all pairs. A measurement of what the rules do, not a policy to ship: a shipped one
is trained with them (``train --corner-hold --settle-first``).

    python docs/experiments/tracing_rules_untrained.py MANIFEST
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
from pathlib import Path

from acord_bench.evaluation.unseen import compare
from acord_bench.policies.serving import policy_paths

VARIANTS = (("as trained", {}), ("+ corner hold", {"corner_hold": True}),
            ("+ corner hold + settle first", {"corner_hold": True, "settle_first": True}))


def with_rules(manifest: Path, rules: dict[str, bool], directory: Path) -> Path:
    """A copy of ``manifest`` (and its weights) in ``directory`` with ``rules`` in its
    ``extra``."""
    weights, manifest = policy_paths(manifest)
    data = json.loads(manifest.read_text())
    data["extra"] = {**data["extra"], **rules}
    shutil.copy(weights, directory / data["weights"]["file"])
    out = directory / manifest.name
    out.write_text(json.dumps(data))
    return out


def main(manifest: Path) -> None:
    rows = {}
    for name, rules in VARIANTS:
        with tempfile.TemporaryDirectory() as tmp:
            result = compare("open", policy=with_rules(manifest, rules, Path(tmp)))
        worst: dict[str, float] = {}
        for row in result["rows"]:
            worst[row["shape"]] = min(worst.get(row["shape"], 0.0), row["difference"])
        rows[name] = (worst, result["largest_gap"])
        print(f"{name}: largest gap {result['largest_gap']:.3f}", flush=True)
    shapes = list(next(iter(rows.values()))[0])
    print("\n| policy served | " + " | ".join(shapes) + " | largest gap |")
    print("|---" * (len(shapes) + 2) + "|")
    for name, (worst, largest) in rows.items():
        print(f"| {name} | " + " | ".join(f"{worst[s]:+.3f}" for s in shapes)
              + f" | {largest:.3f} |")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(Path(sys.argv[1]))
