"""Expected state paths: the first difference between the states entered and the stated
path is named (the check behind a scenario's expect_states / forbid_states and the kit's
assert_path)."""

from __future__ import annotations

from behaviors.state_path import first_unknown_state, path_difference

#: The cooperative handover: idle at 0 s, then each state entered.
HANDOVER = [
    (0.0, "idle"),
    (0.2, "acquire"),
    (0.8, "transport"),
    (3.7, "present"),
    (4.9, "engaged"),
    (5.3, "releasing"),
    (5.6, "verify"),
    (5.7, "retreat"),
    (8.6, "done"),
]


def test_a_path_that_passes_through_the_expected_states_in_order_agrees() -> None:
    assert (
        path_difference(HANDOVER, ["present", "engaged", "releasing", "verify", "retreat"]) is None
    )
    assert path_difference(HANDOVER, ["present", "releasing", "done"]) is None
    assert path_difference(HANDOVER, ["idle", "acquire"], ["fault", "regrasp"]) is None
    assert path_difference(HANDOVER) is None


def test_the_first_expected_state_missing_is_named_with_where_the_path_went() -> None:
    difference = path_difference(HANDOVER, ["present", "engaged", "grab_lapsed", "present"])
    assert difference == (
        "expect_states[2]: 'grab_lapsed' was not entered after 'engaged' at 4.900 s; from "
        "there the path went engaged -> releasing -> verify -> retreat -> done"
    )


def test_expected_states_out_of_order_differ_at_the_first_one_out_of_place() -> None:
    difference = path_difference(HANDOVER, ["releasing", "engaged"])
    assert difference is not None and difference.startswith("expect_states[1]: 'engaged'")


def test_an_expected_state_never_entered_names_the_whole_path() -> None:
    difference = path_difference(HANDOVER[:4], ["approach"])
    assert difference == (
        "expect_states[0]: 'approach' was never entered; the path: "
        "idle -> acquire -> transport -> present"
    )


def test_a_state_entered_twice_must_be_expected_twice_to_match_twice() -> None:
    again = [*HANDOVER[:5], (5.0, "grab_lapsed"), (5.2, "present"), (6.0, "engaged")]
    assert path_difference(again, ["engaged", "grab_lapsed", "present", "engaged"]) is None
    difference = path_difference(again, ["engaged", "present", "engaged", "present"])
    assert difference is not None and difference.startswith("expect_states[3]: 'present'")


def test_entering_a_forbidden_state_is_the_difference_at_its_time() -> None:
    bumped = [*HANDOVER[:3], (1.0, "transport_paused"), (1.5, "transport"), *HANDOVER[3:]]
    difference = path_difference(bumped, ["present", "engaged", "fault"], ["transport_paused"])
    # The forbidden entry comes first in time: it is reported, not the missing fault.
    assert difference is not None
    assert difference.startswith("forbid_states: entered 'transport_paused' at 1.000 s")


def test_unknown_state_names_are_found_with_their_index() -> None:
    assert first_unknown_state(["present", "engaged"]) is None
    assert first_unknown_state(["present", "relasing", "Engaged"]) == (1, "relasing")
