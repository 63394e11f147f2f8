"""The catalogue of reliability probes (issue 34): each careless or hostile input as data, for
the harness in :mod:`acord_bench.evaluation.reliability`.

The probes are what the issue names: bad numbers, unknown names, malformed data files,
plug-ins that misbehave in every way a process can, names that try to leave ``--out``,
folders and files that are someone else's, damaged or foreign results stores, baselines that
could let ``check`` pass without checking, policies and checkpoints that carry code,
recordings and study data that lie, the Ray backend's addresses, and names that are markup,
formulas or mathtext. Each probe's expectation is what a user may rely on, not what the code
happens to do. Episodes are kept tiny (one controller, one shape, one user, one seed).
"""

from __future__ import annotations

from acord_bench.evaluation.reliability import Probe
from acord_bench.evaluation.reliability_baselines import check_probes
from acord_bench.evaluation.reliability_data_files import data_files
from acord_bench.evaluation.reliability_inputs import names, numbers
from acord_bench.evaluation.reliability_kit import files
from acord_bench.evaluation.reliability_outputs import folder_probes, path_probes
from acord_bench.evaluation.reliability_plugins import plugin_probes, ray_probes
from acord_bench.evaluation.reliability_store import store_probes
from acord_bench.evaluation.reliability_text import env_probes, text_probes
from acord_bench.evaluation.reliability_trust import human_probes, policy_probes

__all__ = ["NOTES", "PROBES", "all_probes", "files"]


#: What the page says of these probes, under the harness's notes.
NOTES = """\
Why the probes are these: each is an input a careless or hostile user can give, from the
classes of issue 34, and the old hand-made page's 49. A sweep is kept tiny (the tracer on the
house for the steady user, seed 0, one worker, no HTML report unless the probe reads it;
the signal probes need 40 episodes to land mid-sweep). The plug-ins
are written to `$S/plugins`: `relplug:<Class>` misbehaves as the probe says (sleeps,
`sys.exit`, `os._exit`, reads address 0, SIGKILLs itself, NaN or a wrong shape, a child
process, patched scoring, writes to the store, a `fingerprint()` that hangs or raises),
`badimport` and `exitimport` fail at import, and `acord_marker` leaves a file when imported, so
a data file that makes acord-bench import it shows as *outside its place*. The recording and
the study are made once per page by `play` and `study` (scripted, no GUI) on a 60 mm line.
A right result's check is the one the user relies on: rows and their reasons in the store,
scores equal to a clean run's, files inside `--out`, names inert in the Markdown, the CSV
and the HTML, no process left behind.
"""


def all_probes() -> list[Probe]:
    return [
        *numbers(),
        *names(),
        *data_files(),
        *plugin_probes(),
        *path_probes(),
        *folder_probes(),
        *store_probes(),
        *check_probes(),
        *policy_probes(),
        *human_probes(),
        *ray_probes(),
        *text_probes(),
        *env_probes(),
    ]


#: Every probe of the page, in its order.
PROBES = all_probes()
