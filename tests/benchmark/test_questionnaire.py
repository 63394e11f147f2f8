"""The questionnaire as a data file: the shipped one is the paper's (its instruments named),
a bad file names its field, and answers are checked item by item."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acord_bench.errors import ConfigFileError, UnknownNameError
from acord_bench.human.questionnaire import (
    AnswerError,
    available,
    load_questionnaire,
    questionnaire_from_text,
)

CONDITIONS = ("acord", "shared_autonomy", "library")


@pytest.fixture(scope="module")
def paper():  # noqa: ANN201
    return load_questionnaire("paper")


def test_the_shipped_questionnaire_is_the_papers(paper) -> None:  # noqa: ANN001
    assert "paper" in available()
    whens = [s.when for s in paper.sections]
    assert whens[:2] == ["consent", "demographics"] and whens[-1] == "final"
    after = [it for s in paper.sections_when("after_condition") for it in s.items]
    # NASA-TLX: its six subscales, on the 5-point scale the paper adjusted every question to
    tlx = [it for it in after if it.instrument == "nasa_tlx"]
    assert [it.dimension for it in tlx] == [
        "Mental demand",
        "Physical demand",
        "Temporal demand",
        "Performance",
        "Effort",
        "Frustration",
    ]
    likert = [it for it in after if it.kind == "likert"]
    assert likert and all(len(it.labels) == 5 and (it.min, it.max) == (1, 5) for it in likert)
    # the paper's own two items and its open question, in its words
    texts = {it.text for it in after}
    assert {
        "I had control over the robot's behavior.",
        "I could express myself through the robot.",
        "How much do you feel the robot's ability to complete the task depended on your input?",
    } <= texts
    assert any(it.instrument == "utaut" and "fun" in it.text for it in after)
    final = [it for s in paper.sections_when("final") for it in s.items]
    assert [it.dimension for it in final if it.kind == "ranking"] == [
        "Preference",
        "Self-expression",
        "Perceived reliability",
        "Input mechanism",
    ]
    assert {it.text for it in final if it.kind == "text"} == {
        "Any general comments?",
        "How could the interactions be improved?",
    }
    # every instrument says where it comes from
    assert (
        "Hart" in paper.instruments["nasa_tlx"].source
        and "1988" in paper.instruments["nasa_tlx"].source
    )
    assert (
        "Venkatesh" in paper.instruments["utaut"].source
        and "2003" in paper.instruments["utaut"].source
    )
    items = [it for s in paper.sections for it in s.items]
    assert all(it.instrument in paper.instruments for it in items)
    assert len({it.id for it in items}) == len(items)


def test_consent_needs_the_agreeing_option(paper) -> None:  # noqa: ANN001
    ok = paper.check_answers("consent", {"consent": "I agree to take part"})
    assert paper.consent_given(ok)
    no = paper.check_answers("consent", {"consent": "I do not agree"})
    assert not paper.consent_given(no)
    with pytest.raises(AnswerError, match="consent.consent.*is required"):
        paper.check_answers("consent", {})


@pytest.mark.parametrize(
    ("section", "answers", "words"),
    [
        (
            "paper_items",
            {"in_control": 6, "express": 3},
            "in_control: 6 is out of range: a whole number from 1 .* to 5",
        ),
        ("paper_items", {"in_control": 0, "express": 3}, "out of range"),
        ("paper_items", {"in_control": 2.5, "express": 3}, "must be a whole number"),
        ("paper_items", {"in_control": True, "express": 3}, "must be a whole number"),
        ("paper_items", {"in_control": "three", "express": 3}, "must be a whole number"),
        ("paper_items", {"express": 3}, "in_control: is required"),
        ("paper_items", {"in_control": 2, "express": 3, "fun": 4}, "unknown item 'fun'"),
        (
            "background",
            {
                "gender": "Femail",
                "age_range": "18-24",
                "programming": 3,
                "robot_experience": "None",
            },
            "'Femail' is not an option",
        ),
        (
            "background",
            {
                "gender": "Female",
                "age_range": "18-24",
                "programming": 11,
                "robot_experience": "None",
            },
            "programming: 11 is out of range",
        ),
        (
            "rankings",
            {
                "rank_preference": {"acord": 1, "shared_autonomy": 2},
                "rank_expression": {},
                "rank_reliability": {},
                "rank_mechanism": {},
            },
            "misses a rank for 1 of them: a rank from 1 \\(best\\) to 3 for each of the 3 ways",
        ),
        (
            "rankings",
            {
                "rank_preference": {"acord": 1, "shared_autonomy": 2, "library": 4},
                "rank_expression": {},
                "rank_reliability": {},
                "rank_mechanism": {},
            },
            "rank 4 is out of range",
        ),
    ],
)
def test_a_wrong_answer_names_its_item(
    paper,
    section: str,
    answers: dict,  # noqa: ANN001
    words: str,
) -> None:
    with pytest.raises(AnswerError, match=words):
        paper.check_answers(section, answers, CONDITIONS)


def test_answers_are_normalised(paper) -> None:  # noqa: ANN001
    got = paper.check_answers(
        "paper_items", {"in_control": "4", "express": 5, "depended_on_input": "  a lot \n"}
    )
    assert got == {"in_control": 4, "express": 5, "depended_on_input": "a lot"}
    skipped = paper.check_answers(
        "paper_items", {"in_control": 1, "express": 1, "depended_on_input": ""}
    )
    assert skipped["depended_on_input"] is None  # an optional item left blank
    ranks = {
        "rank_preference": {"acord": 1, "shared_autonomy": 1, "library": 3},
        "rank_expression": {"acord": "2", "shared_autonomy": 1, "library": 3},
        "rank_reliability": {"acord": 3, "shared_autonomy": 2, "library": 1},
        "rank_mechanism": {"acord": 1, "shared_autonomy": 2, "library": 3},
    }
    got = paper.check_answers("rankings", ranks, CONDITIONS)
    assert got["rank_preference"] == {"acord": 1, "shared_autonomy": 1, "library": 3}
    assert got["rank_expression"]["acord"] == 2
    partial = paper.check_answers("tlx", {"tlx_mental": 2}, partial=True)
    assert partial == {"tlx_mental": 2}


@settings(max_examples=200, deadline=None)
@given(
    st.one_of(
        st.integers(-5, 10),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=4),
        st.booleans(),
        st.none(),
    )
)
def test_a_likert_answer_is_taken_only_on_its_scale(value: object) -> None:
    q = load_questionnaire("paper")
    item = q.section("paper_items").item("in_control")
    text = value.strip() if isinstance(value, str) else None
    on_scale = (
        (isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= 5)
        or (isinstance(value, float) and value.is_integer() and 1 <= value <= 5)
        or (text is not None and text.isascii() and text.isdigit() and 1 <= int(text) <= 5)
    )
    answers = {"in_control": value, "express": 3}
    if on_scale:
        assert q.check_answers("paper_items", answers)[item.id] == int(float(str(value)))
    else:
        with pytest.raises(AnswerError, match="in_control"):
            q.check_answers("paper_items", answers)


@settings(max_examples=100, deadline=None)
@given(st.permutations([1, 2, 3]), st.lists(st.integers(0, 4), min_size=3, max_size=3))
def test_a_ranking_takes_each_place_once_unless_ties_are_allowed(
    perm: list[int], other: list[int]
) -> None:
    text = """
name = "t"
[[sections]]
id = "final"
title = "Final"
when = "final"
[[sections.items]]
id = "strict"
text = "Rank them"
kind = "ranking"
[[sections.items]]
id = "loose"
text = "Rank them, ties allowed"
kind = "ranking"
ties = true
"""
    q = questionnaire_from_text(text, "t.toml")
    good = dict(zip(CONDITIONS, perm))
    assert q.check_answers("final", {"strict": good, "loose": good}, CONDITIONS)["strict"] == good
    ranks = dict(zip(CONDITIONS, other))
    in_range = all(1 <= r <= 3 for r in other)
    if sorted(other) == [1, 2, 3]:
        q.check_answers("final", {"strict": ranks, "loose": ranks}, CONDITIONS)
    else:
        with pytest.raises(AnswerError, match="strict"):
            q.check_answers("final", {"strict": ranks, "loose": good}, CONDITIONS)
    if in_range:
        q.check_answers("final", {"strict": good, "loose": ranks}, CONDITIONS)
    else:
        with pytest.raises(AnswerError, match="loose"):
            q.check_answers("final", {"strict": good, "loose": ranks}, CONDITIONS)


def test_a_tlx_item_keeps_nasas_21_points() -> None:
    q = questionnaire_from_text(
        """
name = "raw tlx"
[[sections]]
id = "tlx"
title = "TLX"
when = "after_condition"
[[sections.items]]
id = "mental"
text = "How mentally demanding was the task?"
kind = "tlx"
""",
        "tlx.toml",
    )
    item = q.section("tlx").item("mental")
    assert (item.min, item.max, item.step, item.labels) == (0, 100, 5, ("Very low", "Very high"))
    assert q.check_answers("tlx", {"mental": 35}) == {"mental": 35}
    for bad, words in ((37, "not on the scale"), (105, "out of range"), (-5, "out of range")):
        with pytest.raises(AnswerError, match=words):
            q.check_answers("tlx", {"mental": bad})


_BASE = """
name = "mine"
[scales.agree]
labels = ["no", "maybe", "yes"]
[[sections]]
id = "after"
title = "After"
when = "after_condition"
[[sections.items]]
id = "q1"
text = "Was it good?"
kind = "likert"
scale = "agree"
"""


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        (('kind = "likert"', 'kind = "slider"'), "sections[0].items[0].kind", "must be one of"),
        (
            ('scale = "agree"', 'scale = "agreed"'),
            "sections[0].items[0].scale",
            "unknown scale 'agreed'; did you mean 'agree'",
        ),
        (('scale = "agree"', ""), "sections[0].items[0].scale", "either 'scale'"),
        (
            ('scale = "agree"', 'scale = "agree"\noptions = ["a"]'),
            "sections[0].items[0].options",
            "unknown field 'options'",
        ),
        (('id = "q1"', 'id = "Q 1"'), "sections[0].items[0].id", "lowercase identifier"),
        (('when = "after_condition"', 'when = "later"'), "sections[0].when", "must be one of"),
        (
            ('labels = ["no", "maybe", "yes"]', 'labels = ["no"]'),
            "scales.agree.labels",
            "2 to 11 labels",
        ),
        (
            ('text = "Was it good?"', 'text = ""'),
            "sections[0].items[0].text",
            "the question's text",
        ),
        (('name = "mine"', 'name = "mine"\ntitle = "x"'), "title", "unknown table 'title'"),
    ],
)
def test_a_bad_questionnaire_names_its_file_and_field(
    tmp_path: Path, change: tuple[str, str], field: str, words: str
) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(_BASE.replace(*change, 1), encoding="utf-8")
    with pytest.raises(ConfigFileError, match=words) as info:
        load_questionnaire(path)
    assert info.value.path == str(path) and info.value.field == field, str(info.value)


@pytest.mark.parametrize(
    ("extra", "field", "words"),
    [
        (
            """
[[sections.items]]
id = "q1"
text = "Again?"
kind = "text"
""",
            "sections[0].items[1].id",
            "given twice",
        ),
        (
            """
[[sections.items]]
id = "r"
text = "Rank"
kind = "ranking"
""",
            "sections[0].items[1].kind",
            "belongs in a section with when = 'final'",
        ),
        (
            """
[[sections.items]]
id = "n"
text = "How many?"
kind = "number"
min = 0
""",
            "sections[0].items[1].max",
            "'min' and 'max'",
        ),
        (
            """
[[sections.items]]
id = "c"
text = "Which?"
kind = "choice"
options = ["a", "b"]
agree = "c"
""",
            "sections[0].items[1].agree",
            "one of the options",
        ),
        (
            """
[[sections.items]]
id = "u"
text = "Who?"
kind = "text"
instrument = "nasa"
""",
            "sections[0].items[1].instrument",
            "unknown instrument 'nasa'",
        ),
        (
            """
[[sections]]
id = "consent"
title = "Consent"
when = "consent"
[[sections.items]]
id = "ok"
text = "Agree?"
kind = "choice"
options = ["yes", "no"]
""",
            "sections[1].items",
            "needs a choice item with 'agree'",
        ),
    ],
)
def test_a_questionnaires_cross_checks_name_their_field(
    tmp_path: Path, extra: str, field: str, words: str
) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(_BASE + extra, encoding="utf-8")
    with pytest.raises(ConfigFileError, match=words) as info:
        load_questionnaire(path)
    assert info.value.field == field, str(info.value)


def test_an_unknown_questionnaire_name_lists_the_shipped_ones(tmp_path: Path) -> None:
    with pytest.raises(UnknownNameError, match="Did you mean 'paper'"):
        load_questionnaire("papr")
    with pytest.raises(ConfigFileError, match="no such questionnaire file"):
        load_questionnaire(tmp_path / "absent.toml")
    (tmp_path / "broken.toml").write_text("name = [", encoding="utf-8")
    with pytest.raises(ConfigFileError, match="not valid TOML"):
        load_questionnaire(tmp_path / "broken.toml")


def test_a_number_past_floats_range_is_a_wrong_answer_not_a_crash(paper) -> None:  # noqa: ANN001
    """10**400 typed as an answer overflowed in the finiteness check (OverflowError)."""
    with pytest.raises(AnswerError, match="must be a whole number") as caught:
        paper.check_answers(
            "paper_items", {"in_control": 10**400, "express": 5, "depended_on_input": ""}
        )
    assert len(str(caught.value)) < 300  # the answer shown by its first digits


def test_a_ranking_error_names_no_condition(paper) -> None:  # noqa: ANN001
    """A participant reads the message: a controller's name in it (the condition keys) told
    them which way of painting is the method under test."""
    rest = {"rank_expression": {}, "rank_reliability": {}, "rank_mechanism": {}}
    for ranks in (
        {"acord": 1, "shared_autonomy": 2},
        {"acord": 1, "shared_autonomy": 2, "library": 9},
    ):
        with pytest.raises(AnswerError) as err:
            paper.check_answers("rankings", {"rank_preference": ranks, **rest}, CONDITIONS)
        assert not any(c in str(err.value) for c in CONDITIONS), str(err.value)
