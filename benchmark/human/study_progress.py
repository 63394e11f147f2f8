"""What a participant has still to do, from their record as read: the next session of their
plan (:func:`next_trial`) and the questionnaire's sections still to answer, in the order they
are asked (:func:`pending`). The study folder's :class:`~acord_bench.human.registry.Registry`
asks these of a record it has just read."""

from __future__ import annotations

from acord_bench.human.questionnaire import Questionnaire
from acord_bench.human.study_design import Trial
from acord_bench.human.study_files import Participant


def next_trial(p: Participant) -> Trial | None:
    """The first session of the plan not recorded yet (practice runs of a condition whose
    trials are all recorded are skipped), or None when every trial is."""
    for i, trial in enumerate(p.trials):
        if p.trial_done(trial):
            continue
        if trial.practice and all(
            p.trial_done(t)
            for t in p.trials[i + 1 :]
            if t.condition == trial.condition and not t.practice
        ):
            continue
        return trial
    return None


def condition_trials(p: Participant, condition: str) -> list[Trial]:
    """A condition's scored trials (practice left out), in plan order."""
    return [t for t in p.trials if t.condition == condition and not t.practice]


def pending(p: Participant, q: Questionnaire) -> list[tuple[str, str | None]]:
    """What this person has still to answer, as (section id, condition or None), in the
    order it is asked: consent and demographics first, each condition's sections once its
    trials are recorded, the final sections once every condition's are answered and every
    trial recorded."""
    out: list[tuple[str, str | None]] = []
    for when in ("consent", "demographics"):
        out += [(s.id, None) for s in q.sections_when(when) if p.answers(s.id) is None]
    for condition in p.order:
        if all(p.trial_done(t) for t in condition_trials(p, condition)):
            out += [
                (s.id, condition)
                for s in q.sections_when("after_condition")
                if p.answers(s.id, condition) is None
            ]
    if (
        all(
            p.answers(s.id, c) is not None
            for c in p.order
            for s in q.sections_when("after_condition")
        )
        and next_trial(p) is None
    ):
        out += [(s.id, None) for s in q.sections_when("final") if p.answers(s.id) is None]
    return out


__all__ = ["condition_trials", "next_trial", "pending"]
