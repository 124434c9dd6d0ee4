"""The verdict's residual lines: channels whose lines lie within the periodogram's main lobe are one line."""

from conex_jsb.validation.report import line_groups


def test_lines_within_a_lobe_are_one_line_and_the_largest_group_comes_first():
    omega = {"phi": 2.09, "tau_rear": 16.33, "psi": 2.09, "q": 16.5, "p": 2.30, "theta": 5.0}
    assert line_groups(omega, 0.42) == [(2.09, ["phi", "psi", "p"]), (16.415, ["tau_rear", "q"]), (5.0, ["theta"])]
    assert line_groups({"phi": 2.0, "psi": 2.5}, 0.42) == [(2.0, ["phi"]), (2.5, ["psi"])]
    assert line_groups({}, 0.42) == []
