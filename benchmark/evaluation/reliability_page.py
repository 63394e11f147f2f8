"""``results/reliability.md``: run the probes of the catalogue
(:mod:`acord_bench.evaluation.reliability_probes`) through the harness
(:mod:`acord_bench.evaluation.reliability`) and write the page (:func:`write_reliability`)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path

from acord_bench.evaluation.reliability import (
    PARALLEL,
    PASSING,
    VERDICTS,
    Outcome,
    Probe,
    run_probes,
    section_names,
    select,
)
from acord_bench.evaluation.reliability_probes import NOTES as PROBE_NOTES
from acord_bench.evaluation.reliability_probes import PROBES
from acord_bench.outputs import write_text_atomic
from acord_bench.provenance import Provenance, capture_provenance

NOTES = """\
Each probe is a careless or hostile input, run as the real command in a fresh sandbox folder
`$S` (with a folder `victim` beside it, and the probe's plug-ins on `PYTHONPATH`), and judged
by one rule (`benchmark/evaluation/reliability.py`): **clear error** (the expected exit
status, 2 unless said, and one line on stderr naming what is wrong), **right result** (the
check beside it found the result right), **unexpected error** (a traceback, an "unexpected
error" line, another exit status, an error of several lines, or another error than the one
expected), **silently accepted** (a clear error was due and the command went on, or its
result is wrong), **data loss** (a file of the user's, or of `victim`, changed or vanished),
**outside its place** (something changed or appeared outside the paths the probe may write),
**hung** (past its time limit). The snapshots before and after cover the sandbox and
`victim` byte for byte; argparse's usage lines above its error line, PyBullet's banner and
progress bars are not counted as lines. A probe that does not pass is listed as it is: the
probes are never weakened to pass. The probes are
`benchmark/evaluation/reliability_probes.py`; this page is generated, do not edit it by hand.
"""


def _cell(text: str) -> str:
    from acord_bench.outputs import md_text

    return md_text(text)


def _code(text: str, limit: int = 150) -> str:
    text = " ".join(text.split())
    if len(text) > limit:
        text = text[: limit - 1] + "…"
    return "`" + text.replace("`", "'").replace("|", "\\|") + "`"


def _short(text: str, limit: int = 220) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


def render_page(
    outcomes: Sequence[Outcome],
    *,
    command: str,
    wall_s: float,
    only: str | None = None,
    notes: str = "",
    provenance: Provenance | None = None,
) -> str:
    """The page: notes (the harness's, then the catalogue's ``notes``), command and machine,
    the verdict counts, one table per class. ``provenance``: the run's, taken before the
    probes ran (default: taken now)."""
    provenance = provenance or capture_provenance()
    lines = [
        "# Reliability probes",
        "",
        NOTES.rstrip(),
        "",
        *([notes.rstrip(), ""] if notes else []),
        f"Command: `{command}`" + (f" (only the class `{only}`)" if only else ""),
        "",
        f"Machine: {provenance.machine}; {len(outcomes)} probes in {wall_s:.0f} s, "
        f"{PARALLEL} at a time.",
        "",
        f"Versions: {provenance.versions_line()}.",
        "",
        "| verdict | count |",
        "|---|---|",
    ]
    for verdict in VERDICTS:
        lines.append(f"| {verdict} | {sum(o.verdict == verdict for o in outcomes)} |")
    failing = [o for o in outcomes if o.verdict not in PASSING]
    if failing:
        lines += [
            "",
            "Not passing: "
            + ", ".join(f"{_cell(o.probe.name)} ({o.verdict})" for o in failing)
            + ".",
        ]
    for section in section_names(o.probe for o in outcomes):
        lines += [
            "",
            f"## {_cell(section)}",
            "",
            "| probe | command | expected | observed | verdict |",
            "|---|---|---|---|---|",
        ]
        for o in outcomes:
            if o.probe.section == section:
                given = o.probe.given()
                shown = _code(o.probe.display()) + (
                    f" ({_cell(_short(given, 160))})" if given else ""
                )
                lines.append(
                    f"| {_cell(o.probe.name)} | {shown} | "
                    f"{_cell(_short(o.probe.expect.describe(), 120))} | "
                    f"{_cell(_short(o.observed))} | **{o.verdict}** |"
                )
    return "\n".join(lines) + "\n"


def write_reliability(
    out: Path,
    *,
    only: str | None = None,
    command: str,
    probes: Sequence[Probe] | None = None,
    progress: Callable[[Outcome], None] | None = None,
) -> list[Outcome]:
    """Run the probes (all, ``only`` one class, or ``probes``), write the page to ``out``."""
    notes = ""
    if probes is None:
        notes, probes = PROBE_NOTES, PROBES
    chosen = select(probes, only)
    provenance = capture_provenance()  # the code the probes run is the code of their start
    started = time.monotonic()
    outcomes = run_probes(chosen, progress=progress)
    page = render_page(
        outcomes,
        command=command,
        wall_s=time.monotonic() - started,
        only=only,
        notes=notes,
        provenance=provenance,
    )
    write_text_atomic(out, page)
    return outcomes
