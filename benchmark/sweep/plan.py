"""A sweep's plan: every controller x scenario x user x seed, resolved and checked before
anything runs, as a lazy sequence of :class:`~acord_bench.sweep.job.Job` (:func:`plan`)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any, overload

from acord_bench.errors import AcordBenchError
from acord_bench.seeding import MAX_SEED
from acord_bench.sweep.job import Job, _user_digest, content_digest
from acord_bench.sweep.labels import label_protocols, labels, protocol_digest
from acord_bench.sweep.plugins import plugin_metadata

#: A plan with more episodes than this asks for ``--yes`` (``plan(..., yes=True)``).
MAX_PLANNED = 100_000


class Plan(Sequence[Job]):
    """The jobs of a sweep, made on demand (a plan of millions of episodes holds no list)."""

    def __init__(
        self,
        protocols: Sequence[tuple[str, dict[str, Any], str]],
        controllers: Sequence[dict[str, Any]],
        scenarios: Sequence[dict[str, Any]],
        users: Sequence[dict[str, Any]],
        seeds: Sequence[int | None],
        env_kwargs: dict[str, Any],
    ) -> None:
        self._axes = (list(protocols), list(controllers), list(scenarios), list(users), list(seeds))
        self._env_kwargs = env_kwargs

    def __len__(self) -> int:
        n = 1
        for axis in self._axes:
            n *= len(axis)
        return n

    def _job(
        self,
        p: tuple[str, dict[str, Any], str],
        c: dict[str, Any],
        s: dict[str, Any],
        u: dict[str, Any],
        seed: int | None,
    ) -> Job:
        from acord_bench.metrics import SCORING_VERSION

        if seed is None:  # a plan whose users carry their own seeds (a study's participants)
            seed = int(u["seed"])
        return Job(
            c["spec"],
            s["spec"],
            u["spec"],
            int(seed),
            dict(self._env_kwargs),
            {},
            c["version"],
            p[0],
            p[1],
            scenario_digest=s["digest"],
            user_digest=u["digest"],
            controller_identity=c["identity"],
            controller_fingerprint=c["fingerprint"],
            scoring_version=SCORING_VERSION,
            scenario_label=s["label"],
            user_label=u["label"],
            user_identity=u["identity"],
            protocol_label=p[2],
        )

    def hashed_labels(self) -> list[tuple[str, str, str]]:
        """(axis, label, spec) of each protocol, scenario and user whose label carries a
        content hash (two contents of one name, or a name the tables keep for themselves):
        what a results page says each such label is."""
        protocols = [("protocol", p[2], p[0]) for p in self._axes[0] if "#" in p[2]]
        return protocols + [
            (axis, e["label"], e["spec"])
            for axis, entries in (("scenario", self._axes[2]), ("user", self._axes[3]))
            for e in entries
            if "#" in e["label"]  # a user without one shows as typed (label "")
        ]

    def __iter__(self) -> Iterator[Job]:
        import itertools

        for combo in itertools.product(*self._axes):
            yield self._job(*combo)

    @overload
    def __getitem__(self, index: int) -> Job: ...
    @overload
    def __getitem__(self, index: slice) -> list[Job]: ...
    def __getitem__(self, index: int | slice) -> Job | list[Job]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        n = len(self)
        if index < 0:
            index += n
        if not 0 <= index < n:
            raise IndexError(index)
        picks = []
        for axis in reversed(self._axes):
            index, i = divmod(index, len(axis))
            picks.append(axis[i])
        return self._job(*reversed(picks))


class Plans(Sequence[Job]):
    """Several plans as one sequence of jobs, in order (a sweep whose recordings replay only
    where they were recorded: the simulated users' plan, then one plan a recording)."""

    def __init__(self, parts: Sequence[Plan]) -> None:
        self._parts = [part for part in parts if len(part)]

    def __len__(self) -> int:
        return sum(len(part) for part in self._parts)

    def hashed_labels(self) -> list[tuple[str, str, str]]:
        return _unique(row for part in self._parts for row in part.hashed_labels())

    def __iter__(self) -> Iterator[Job]:
        for part in self._parts:
            yield from part

    @overload
    def __getitem__(self, index: int) -> Job: ...
    @overload
    def __getitem__(self, index: slice) -> list[Job]: ...
    def __getitem__(self, index: int | slice) -> Job | list[Job]:
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        n = len(self)
        if index < 0:
            index += n
        if not 0 <= index < n:
            raise IndexError(index)
        for part in self._parts:
            if index < len(part):
                return part[index]
            index -= len(part)
        raise IndexError(index)


def _unique(items: Iterable[Any]) -> list[Any]:
    return list(dict.fromkeys(items))


def plan(
    controllers: Sequence[str],
    scenarios: Sequence[str],
    users: Sequence[str],
    seeds: Sequence[int],
    *,
    protocols: Sequence[str] = ("paper",),
    env_kwargs: dict[str, Any] | None = None,
    yes: bool = False,
    max_planned: int = MAX_PLANNED,
    user_seeds: Mapping[str, int] | None = None,
) -> Plan | Plans:
    """The jobs, after resolving every name (unknown names fail before anything runs).

    Each job's key holds the content of what decides its result (see :class:`Job`). The
    plan is lazy; one of more than ``max_planned`` episodes needs ``yes=True``. With
    ``user_seeds`` (every user's own seed) each user runs its one seed and ``seeds`` must be
    empty: a simulated study's participants, each with a seed of their own.
    """
    from acord_bench.controllers.registry import BUILTIN, controller_class, controller_identity
    from acord_bench.errors import CheckpointError
    from acord_bench.protocol import builtin_protocols, load_protocol
    from acord_bench.reports.ranking import OVERALL
    from acord_bench.scenarios.paper_checks import (
        DEFAULT_PAPER_CENTER,
        DEFAULT_PAPER_SIZE,
        check_on_paper,
    )
    from acord_bench.scenarios.shapes import builtin_scenarios, load_scenario
    from acord_bench.scenarios.users import builtin_users, load_user

    seeds = _unique(int(s) for s in seeds)
    if user_seeds is not None:
        if seeds:
            raise AcordBenchError("give seeds, or every user its own seed, not both")
        missing = [u for u in users if u not in user_seeds]
        if missing:
            raise AcordBenchError(f"user {missing[0]!r} has no seed of its own")
        seeds = [int(v) for v in user_seeds.values()]
    bad = [s for s in seeds if not 0 <= s <= MAX_SEED]
    if bad:
        raise AcordBenchError(f"seeds must be whole numbers from 0 to {MAX_SEED}, got {bad[0]}")
    ctrl_entries = []
    for c in _unique(controllers):
        if c not in BUILTIN:
            # A plug-in's code never runs in the sweep's own process (it holds the store):
            # its version and fingerprint come from a process of their own, with a time limit.
            ctrl_entries.append({"spec": c, **plugin_metadata(c)})
            continue
        cls = controller_class(c)
        try:
            fingerprint = str(cls.fingerprint())
        except CheckpointError as exc:  # the episodes will say so, as error rows
            fingerprint = f"unreadable: {exc}"
        ctrl_entries.append(
            {
                "spec": c,
                "version": str(getattr(cls, "version", "1")),
                "identity": controller_identity(c),
                "fingerprint": fingerprint,
            }
        )
    scen_entries, loaded = [], []
    for s in _unique(scenarios):
        sc = load_scenario(s)  # validates names and files, with the file and field on error
        loaded.append(sc)
        scen_entries.append(
            {
                "spec": s,
                "name": sc.name,
                "digest": content_digest(sc, skip=("source", "name", "description")),
            }
        )
    known_scenarios = set(builtin_scenarios())

    def builtin_scenario(name: str) -> str | None:
        if name not in known_scenarios:
            return None
        return content_digest(load_scenario(name), skip=("source", "name", "description"))

    labels(scen_entries, builtin_scenario, frozenset({OVERALL}))
    user_entries, user_specs = [], []
    for u in _unique(users):
        spec = load_user(u)
        user_specs.append(spec)
        identity = _user_identity(u, spec)
        user_entries.append(
            {
                "spec": u,
                "name": getattr(spec, "name", u),
                "digest": _user_digest(_named(spec, identity)),
                "identity": identity,
            }
        )
    known_users = set(builtin_users())

    def builtin_user(name: str) -> str | None:
        if name not in known_users:
            return None
        return _user_digest(load_user(name))

    labels(user_entries, builtin_user)
    for e in user_entries:  # rows show the user as typed, unless its name is ambiguous
        if "#" not in e["label"]:
            e["label"] = ""
        if user_seeds is not None:
            e["seed"] = int(user_seeds[e["spec"]])
    resolved = []
    longest: tuple[float, str, str] = (0.0, "", "")  # the longest episode (s), its shape, protocol
    for p in _unique(protocols):
        proto = load_protocol(p)
        resolved.append((p, proto.as_dict()))
        # a shape that does not fit on this protocol's paper fails here, with its file and
        # field, not as an error row for every episode of it
        made_env = {**proto.env_kwargs(), **(env_kwargs or {})}
        world = made_env.get("world_kwargs") or {}
        centre = world.get("paper_center", DEFAULT_PAPER_CENTER)
        for sc in loaded:
            check_on_paper(sc, centre, world.get("paper_size", DEFAULT_PAPER_SIZE))
            # nor does a step limit that no seed's path fits in (a few steps short: the
            # episodes say so, each from its own start)
            steps = path_steps(sc, made_env, centre)
            check_step_limit(sc, p, made_env, steps)
            longest = max(longest, (longest_episode_s(sc, made_env, steps), sc.name, p))
    # nor does a user whose every change of style comes after every episode has ended
    for spec in user_specs:
        check_change_times(spec, *longest)
    # one name and content (its description aside, as for scenarios) is one protocol twice
    _refuse_twins(
        "--protocol", [(p, f"{d.get('name', p)}|{protocol_digest(d)}") for p, d in resolved]
    )
    resolved = label_protocols(resolved, builtin_protocols(), load_protocol)
    _refuse_twins("--scenarios", [(e["spec"], f"{e['name']}|{e['digest']}") for e in scen_entries])
    _refuse_twins("--users", [(e["spec"], f"{e['identity']}|{e['digest']}") for e in user_entries])
    seed_axis = seeds if user_seeds is None else [None]
    made = dict(env_kwargs or {})
    simulated, replays = _recording_axes(user_entries, scen_entries, resolved, ctrl_entries)
    parts = [Plan(resolved, ctrl_entries, scen_entries, simulated, seed_axis, made)]
    parts += [Plan(p, c, s, [u], seed_axis, made) for u, (p, c, s) in replays]
    jobs: Plan | Plans = parts[0] if len(parts) == 1 else Plans(parts)
    if len(jobs) > max_planned and not yes:
        raise AcordBenchError(
            f"this sweep plans {len(jobs):,} episodes, more than {max_planned:,}; check "
            "--controllers, --scenarios, --users and --seeds, or pass --yes to run it anyway"
        )
    return jobs


def path_steps(
    scenario: Any, env_kwargs: Mapping[str, Any], paper_center: Any
) -> tuple[int, int] | None:
    """The fewest and the most steps the painting policy's path of ``scenario`` takes in an
    env of ``env_kwargs`` over every start it draws
    (:func:`~acord_bench.scenarios.env_reference.reference_steps_bounds`); None where no
    policy moves the brush (the open protocols)."""
    from acord_bench.scenarios import env_args
    from acord_bench.scenarios.env_reference import reference_steps_bounds

    speed = env_kwargs.get("reference_speed")
    if speed is None:
        return None
    dt = float(env_kwargs.get("control_dt", env_args.CONTROL_DT))
    settle = int(round(float(env_kwargs.get("settle_s", env_args.SETTLE_S)) / dt))
    jitter = float(env_kwargs.get("start_jitter", env_args.START_JITTER))
    waypoints = scenario.waypoints_xy(tuple(paper_center))
    return reference_steps_bounds(waypoints, float(speed), dt, settle, jitter)


def longest_episode_s(
    scenario: Any, env_kwargs: Mapping[str, Any], steps: tuple[int, int] | None
) -> float:
    """The most seconds an episode of ``scenario`` can last in an env of ``env_kwargs``: its
    step limit, or, under a painting policy, the path's ``steps`` (:func:`path_steps`) from
    its farthest start."""
    from acord_bench.scenarios import env_args

    dt = float(env_kwargs.get("control_dt", env_args.CONTROL_DT))
    limit = int(env_kwargs.get("max_steps") or scenario.max_steps)
    return (limit if steps is None else min(limit, steps[1])) * dt


def check_change_times(spec: Any, longest_s: float, scenario: str, protocol: str) -> None:
    """Refuse a user whose intent changes style in seconds (``at_s``) only after the longest
    episode of the sweep (``longest_s``, of ``scenario`` under ``protocol``) has ended: in
    none of its episodes would it change at all (one that changes within some is its own
    choice). The error names the user's file."""
    from acord_bench.errors import ConfigFileError
    from acord_bench.scenarios.intents import TIME
    from acord_bench.scenarios.user_spec import UserSpec

    # a simulated user's (a recording replays what its person did, whatever they were asked)
    intent = spec.intent if isinstance(spec, UserSpec) else None
    if intent is None or intent.basis != TIME or not scenario:
        return
    changes = intent.change_points() or tuple(getattr(intent, "points", ())[1:])
    if changes and min(changes) > longest_s:
        raise ConfigFileError(
            spec.source,
            "intent",
            f"its first change of style is at {min(changes):g} s, after every episode of this "
            f"sweep has ended (the longest, {scenario} under {protocol!r}, lasts at most "
            f"{longest_s:.1f} s), so it never changes: give the change a time within the "
            "episode, or a place on the path (at = 0 to 1), which every shape reaches",
        )


def check_step_limit(
    scenario: Any, protocol: str, env_kwargs: Mapping[str, Any], steps: tuple[int, int] | None
) -> None:
    """Refuse ``scenario`` where its file's ``task.max_steps`` cannot hold the path that
    ``protocol``'s painting policy takes from any start (``steps``: :func:`path_steps`; the
    error names the file and the field), before the sweep runs: each of its episodes would
    be an error row."""
    from acord_bench.errors import ConfigFileError

    if steps is None or env_kwargs.get("max_steps") is not None:
        return  # no policy's path (the open protocol), or a step limit of the sweep's own
    needed, enough = steps
    if needed > scenario.max_steps:
        raise ConfigFileError(
            scenario.source,
            "task.max_steps",
            f"{scenario.max_steps} steps cannot hold scenario {scenario.name!r} under protocol "
            f"{protocol!r}: its reference path takes at least {needed} steps at "
            f"{float(env_kwargs['reference_speed']) * 1000:g} mm/s from any start; raise "
            f"task.max_steps to at least {enough} (that holds it from every start)",
        )


def _user_identity(spec_text: str, spec: Any) -> str:
    """How a job's key names the user ``spec_text`` (:attr:`Job.user_identity`): not the path
    as typed, which another spelling of changes, but the resolved name; a participant's, with
    its population's resolved name (its content is in the key's digest either way)."""
    from acord_bench.scenarios.population import (
        is_participant_ref,
        load_population,
        parse_participant_ref,
        participant_ref,
    )

    if is_participant_ref(spec_text):
        population, replication, index = parse_participant_ref(spec_text)
        return participant_ref(load_population(population).name, replication, index)
    return str(getattr(spec, "name", spec_text))


def _named(spec: Any, identity: str) -> Any:
    """``spec`` under the name ``identity`` where they differ (a participant, whose name is its
    reference, path as typed and all), so that its digest holds its content, not a spelling."""
    import dataclasses

    if getattr(spec, "name", identity) == identity or not dataclasses.is_dataclass(spec):
        return spec
    return dataclasses.replace(spec, name=identity)  # pyright: ignore[reportArgumentType]


def _refuse_twins(option: str, entries: list[tuple[str, str]]) -> None:
    """Two entries of one axis that are one thing (the same name and content under two
    spellings: a protocol file copied from ``paper``, a scenario file of a built-in shape)
    plan the same episodes twice: refused, naming both."""
    seen: dict[str, str] = {}
    for spec, identity in entries:
        if identity in seen:
            raise AcordBenchError(
                f"{option}: {seen[identity]!r} and {spec!r} are the same (the same name and "
                "content), so their episodes would be the same ones planned twice: give it "
                "once, or give the copy a name of its own"
            )
        seen[identity] = spec


def _recording_axes(
    users: list[dict[str, Any]],
    scenarios: list[dict[str, Any]],
    protocols: list[tuple[str, dict[str, Any], str]],
    controllers: list[dict[str, Any]],
) -> tuple[list[dict[str, Any]], list[tuple[dict[str, Any], tuple[list[Any], ...]]]]:
    """The simulated users, and for each recording the protocols, controllers and scenarios
    it replays under: only the scenario and protocol it was recorded on, and only controllers
    that take its kind of input (a plug-in's kind is known only in its episode). A study's
    folder holds recordings of both shapes and every input kind, so ``--users`` of a folder
    plans each recording where it can replay. A recording that can replay nowhere in the plan
    is refused before anything runs (each episode would only be an error row, retried at
    every sweep)."""
    from acord_bench.controllers.registry import BUILTIN, controller_class
    from acord_bench.protocol import load_protocol
    from acord_bench.scenarios.recorded_user import RecordingSpec, replay_problem
    from acord_bench.scenarios.users import load_user

    simulated, replays = [], []
    for u in users:
        spec = load_user(u["spec"])
        if not isinstance(spec, RecordingSpec):
            simulated.append(u)
            continue
        rec, problem = spec.recording, ""
        fitting = [(p, s) for p in protocols for s in scenarios]
        kept = []
        for protocol, s in fitting:
            spec_text, proto = s["spec"], load_protocol(protocol[0])
            problem = replay_problem(rec, spec_text, proto, load_protocol) or ""
            if not problem:
                kept.append((protocol, s))
        if not kept:
            raise AcordBenchError(
                f"user {u['spec']!r}: the recording {problem} (and --protocol of the "
                "recording); a sweep over other scenarios takes a recording of each"
            )
        takes = [
            c
            for c in controllers
            if c["spec"] not in BUILTIN or controller_class(c["spec"]).input_kind == rec.input_kind
        ]
        if not takes:
            raise AcordBenchError(
                f"user {u['spec']!r}: the recording holds {rec.input_kind} input, and none of "
                f"the controllers ({', '.join(c['spec'] for c in controllers)}) takes it: add "
                f"a controller that takes {rec.input_kind} input (the session's was "
                f"{rec.controller!r})"
            )
        for axes in _by_protocol(kept):
            replays.append((u, (axes[0], takes, axes[1])))
    return simulated, replays


def _by_protocol(
    pairs: list[tuple[tuple[str, dict[str, Any], str], dict[str, Any]]],
) -> list[tuple[list[tuple[str, dict[str, Any], str]], list[dict[str, Any]]]]:
    """(protocol, scenario) pairs as product axes: one per protocol, with its scenarios."""
    out: dict[str, tuple[list[tuple[str, dict[str, Any], str]], list[dict[str, Any]]]] = {}
    for protocol, scenario in pairs:
        out.setdefault(protocol[0], ([protocol], []))[1].append(scenario)
    return list(out.values())
