"""The transition rule against the thesis's Tables 4.1–4.3 and the sample's climbing sequence."""

import pytest

from helpers.contacts import EXPECTED, SEQUENCE
from mcplan.errors import ConfigError
from mcplan.config import load_config
from stages.contacts.priorities import chain_table, load_chain_table, transition, transitions

PARAMS = load_config()["contacts"]
TABLE = load_chain_table()
ORDER = PARAMS["reference_order"]


def weights_of(t):
    return dict(zip(t.contacts, t.weights))


def test_thesis_table_4_1_elbows_join_supporting_hands():
    before = {"LFoot", "RFoot", "LHand", "RHand"}
    t = transition(before, before | {"LElbow", "RElbow"}, TABLE, ORDER)
    assert set(t.support) == before
    assert set(t.added) == {"LElbow", "RElbow"} and t.removed == ()
    assert set(t.high) == {"LFoot", "RFoot"}
    assert set(t.low) == {"LElbow", "RElbow"}
    w = weights_of(t)
    assert w["LHand"] == pytest.approx(0.1) and w["RHand"] == pytest.approx(0.1)
    assert w["LElbow"] == 1.0 and w["LFoot"] == 1.0
    assert dict(zip(t.contacts, t.dominant))["LHand"] == "LElbow"
    assert t.reference_link == "RFoot"


def test_thesis_table_4_2_left_knee_on_top():
    before = {"RFoot", "LHand", "RHand", "LElbow", "RElbow"}
    t = transition(before, before | {"LKnee"}, TABLE, ORDER)
    assert set(t.high) == {"LElbow", "RElbow", "RFoot"}
    assert set(t.low) == {"LKnee"}
    assert weights_of(t)["RHand"] == pytest.approx(0.1)
    assert t.reference_link == "RFoot"


def test_thesis_table_4_3_right_knee_on_top():
    before = {"LHand", "RHand", "LElbow", "RElbow", "LKnee"}
    t = transition(before, before | {"RKnee"}, TABLE, ORDER)
    assert set(t.high) == {"LElbow", "RElbow", "LKnee"}
    assert set(t.low) == {"RKnee"}
    assert weights_of(t)["LHand"] == pytest.approx(0.1)
    assert t.reference_link == "LKnee"  # no foot left: the knee is the first support in the order


def test_table_climb_sequence_stage_by_stage():
    result = transitions(SEQUENCE, TABLE, ORDER)
    assert len(result) == 9
    for i, (t, (support, added, removed, ref, high, low)) in enumerate(zip(result, EXPECTED)):
        assert set(t.contacts) == SEQUENCE[i], i
        assert set(t.support) == support, i
        assert set(t.added) == added and set(t.removed) == removed, i
        assert t.reference_link == ref, i
        assert set(t.high) == high and set(t.low) == low, i
    # A hand that was the lone dominant of its arm weighs 1.0; once its elbow lands it drops to 0.1.
    assert weights_of(result[3])["LHand"] == pytest.approx(0.1)
    assert weights_of(result[3])["RHand"] == 1.0
    assert weights_of(result[4])["RHand"] == pytest.approx(0.1)


def test_outputs_in_canonical_order_whatever_the_input_order():
    a = transition(["RHand", "LFoot"], ["LHand", "RHand", "LFoot"], TABLE, ORDER)
    assert a.contacts == ("LFoot", "LHand", "RHand")
    assert a.support == ("LFoot", "RHand")


def test_no_common_support_has_no_reference_and_everything_low():
    t = transition({"LFoot", "RFoot"}, {"LKnee", "RKnee"}, TABLE, ORDER)
    assert t.reference_link is None and t.high == () and set(t.low) == {"LKnee", "RKnee"}


def test_model_table_has_arm_and_leg_precedence():
    assert TABLE.chains["left_arm"] == ("LElbow", "LHand")
    assert TABLE.chains["right_leg"] == ("RKnee", "RFoot")
    assert TABLE.weights["RElbow"] == 1.0 and TABLE.weights["RHand"] == pytest.approx(0.1)


def test_missing_model_file_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_chain_table(tmp_path / "contacts.yaml")


def test_chain_table_rejects_a_link_in_two_chains_and_missing_weights():
    chains = {"a": ["LElbow", "LHand"], "b": ["LHand"]}
    with pytest.raises(ConfigError, match="LHand"):
        chain_table(chains, {}, source="x.yaml")
    chains = dict(TABLE.chains)
    weights = dict(TABLE.weights)
    weights["RKnee"] = 0
    with pytest.raises(ConfigError, match="RKnee"):
        chain_table(chains, weights, source="x.yaml")
