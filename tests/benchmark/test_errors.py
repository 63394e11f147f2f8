"""The error a mistyped name gets: the close matches and the known names, in plain English."""

from __future__ import annotations

import pytest

from acord_bench.errors import UnknownNameError


@pytest.mark.parametrize(
    ("kind", "plural"),
    [
        ("scenario", "scenarios"),
        ("probe class", "probe classes"),
        ("policy", "policies"),
        ("input kind", "input kinds"),
        ("questionnaire point", "questionnaire points"),
        ("key", "keys"),
        ("box", "boxes"),
    ],
)
def test_an_unknown_name_lists_the_known_ones_in_the_plural(kind: str, plural: str) -> None:
    error = UnknownNameError(kind, "hart", ["heart", "house"])
    assert (
        str(error) == f"unknown {kind} 'hart'. Did you mean 'heart'? Known {plural}: heart, house."
    )


def test_a_name_far_from_any_gets_no_guess_and_an_empty_registry_says_none() -> None:
    assert "Did you mean" not in str(UnknownNameError("scenario", "zzzz", ["heart"]))
    assert str(UnknownNameError("style", "x", [])).endswith("Known styles: (none).")


def test_a_name_in_another_case_gets_the_name_it_means() -> None:
    assert "Did you mean 'heart'?" in str(UnknownNameError("scenario", "HEART", ["heart", "house"]))


def test_the_closest_name_comes_first() -> None:
    known = ["heavy-upright", "light-upright", "medium-tilted", "medium-upright"]
    assert "Did you mean 'medium-upright'," in str(
        UnknownNameError("style", "medium-uprigt", known)
    )
