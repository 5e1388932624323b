"""Sanity of the contact sequence: no airborne stage unless tagged; short stages and flickers listed."""

import numpy as np
import pytest

from mcplan.config import load_config
from mcplan.errors import InputError
from stages.contacts.sanity import check_no_contact, flickers, short_stages, tagged_everywhere
from stages.contacts.segment import ContactStage
from stages.contacts.tags import Tag

PARAMS = load_config()["contacts"]


def _stages(*spans):
    """Contact stages from (t_start, t_end, contacts) triples."""
    return [ContactStage(k, a, b, 0, 0, frozenset(c)) for k, (a, b, c) in enumerate(spans)]


def _tag(a, b, link="LHand"):
    return Tag(a, b, link, False, None, 2)


def test_a_long_stage_without_contact_is_an_input_error_naming_its_span():
    stages = _stages((0.0, 2.0, {"LFoot"}), (2.0, 2.8, set()), (2.8, 4.0, {"LHand"}))
    with pytest.raises(InputError, match=r"C1 from 2\.000 s to 2\.800 s has no contact for 0\.800 s"):
        check_no_contact(stages, PARAMS, [])


def test_a_short_stage_without_contact_passes():
    check_no_contact(_stages((0.0, 2.0, {"LFoot"}), (2.0, 2.4, set()), (2.4, 4.0, {"LHand"})), PARAMS, [])


def test_tags_covering_the_span_accept_it_and_a_partial_cover_does_not():
    stages = _stages((0.0, 2.0, {"LFoot"}), (2.0, 2.8, set()), (2.8, 4.0, {"LHand"}))
    check_no_contact(stages, PARAMS, [_tag(1.9, 2.5), _tag(2.5, 3.0, "RHand")])
    with pytest.raises(InputError):
        check_no_contact(stages, PARAMS, [_tag(1.9, 2.5), _tag(2.6, 3.0)])
    assert tagged_everywhere([_tag(0, 1), _tag(0.5, 2)], 0.2, 1.8) and not tagged_everywhere([], 0, 1)


def test_short_inner_stages_are_listed_but_not_the_first_or_last():
    stages = _stages((0.0, 0.1, {"LFoot"}), (0.1, 0.25, {"LFoot", "RFoot"}), (0.25, 3.0, {"RFoot"}),
                     (3.0, 3.05, set()))
    assert short_stages(stages, PARAMS) == [{"contact_stage": 1, "t_start": 0.1, "duration_s": 0.15}]


def test_a_release_shorter_than_the_flicker_gap_is_listed():
    t = np.arange(0, 3, 0.01)
    states = {"LHand": (t > 0.5) & ~((t > 1.0) & (t < 1.2)), "RHand": (t > 0.5) & ~((t > 1.0) & (t < 1.6))}
    assert flickers(t, states, PARAMS) == [{"link": "LHand", "t_off": 1.01, "t_on": 1.2}]
