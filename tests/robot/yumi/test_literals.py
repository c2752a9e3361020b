"""RAPID literals round-trip, and the YuMi's joint 7 travels in ``eax_a``."""

import numpy as np
import pytest

from server.robot.yumi.literals import (
    UNUSED_AXIS,
    JointTarget,
    RapidLiteralError,
    format_num,
    format_value,
    parse_value,
    speeddata,
)


def test_unused_axes_are_written_as_rapid_writes_them():
    assert format_num(UNUSED_AXIS) == "9E+09"
    assert parse_value("9E+09") == 9e9
    assert format_num(-12.5) == "-12.5"
    assert format_num(90.0) == "90"


def test_aggregates_strings_and_bools_round_trip():
    value = [[1.5, -2.0, 3e-05], True, 'say "hi" \\ there', [], [False]]
    text = format_value(value)
    assert text == '[[1.5,-2,3E-05],TRUE,"say ""hi"" \\\\ there",[],[FALSE]]'
    assert parse_value(text) == value


def test_jointtarget_keeps_joint_7_in_eax_a_and_round_trips():
    q = np.radians([-71.53, -62.91, 61.10, 17.98, 108.93, 75.66, 139.55])  # URDF order, L_NICE_STATE
    jt = JointTarget.from_urdf(q)
    assert jt.rax_deg[:2] == pytest.approx((-71.53, -62.91))
    assert jt.rax_deg[2] == pytest.approx(17.98)  # ABB axis 3 is the URDF's fourth joint
    assert jt.eax_deg[0] == pytest.approx(61.10)  # the URDF's third joint is ABB's joint 7
    assert jt.eax_deg[1:] == (UNUSED_AXIS,) * 5
    text = jt.literal()
    assert text.endswith(",9E+09,9E+09,9E+09,9E+09,9E+09]]")
    back = JointTarget.parse(text)
    np.testing.assert_allclose(back.to_urdf(), q, atol=1e-6)


@pytest.mark.parametrize(
    "text", ["[[1,2,3],[4,5,6,7,8,9]]", "[1,2]", "[[1,2,3,4,5,6],[1,2,3,4,5,TRUE]]", "[[1,2,3,4,5,6],[7", "abc"]
)
def test_malformed_jointtargets_name_the_problem(text):
    with pytest.raises(RapidLiteralError):
        JointTarget.parse(text)


def test_a_target_without_eax_a_is_not_a_yumi_arm():
    jt = JointTarget((0.0,) * 6)
    with pytest.raises(RapidLiteralError, match="eax_a"):
        jt.to_urdf()


def test_speeddata_is_in_mm_and_degrees():
    assert speeddata(0.2, np.pi) == "[200,180,5000,5000]"
    with pytest.raises(RapidLiteralError):
        speeddata(0.0, 1.0)
    with pytest.raises(RapidLiteralError):
        format_num(float("nan"))
