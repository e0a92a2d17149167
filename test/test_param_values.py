"""Typed parameter values and what ``furuta topic`` shows, without a graph."""
import math

import pytest
from rcl_interfaces.msg import ParameterType
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from furuta_common.param_values import from_python, nested, parameter_file, parse_text, to_python
from furuta_common.params import load_yaml_parameters
from furuta_common.topic_tools import (RateWindow, TopicToolError, csv_line, field_of,
                                       message_class, message_to_dict, rate_text)

T = ParameterType


@pytest.mark.parametrize("text, kind, value", [
    ("2.0", T.PARAMETER_DOUBLE, 2.0), ("1e-06", T.PARAMETER_DOUBLE, 1e-06),
    ("3", T.PARAMETER_INTEGER, 3), ("true", T.PARAMETER_BOOL, True),
    ("zoh", T.PARAMETER_STRING, "zoh"), ("'3'", T.PARAMETER_STRING, "3"),
    ("[1.0, 2.5]", T.PARAMETER_DOUBLE_ARRAY, [1.0, 2.5]),
    ("[1, 2]", T.PARAMETER_INTEGER_ARRAY, [1, 2]), ("[a, b]", T.PARAMETER_STRING_ARRAY, ["a", "b"]),
    ("[", T.PARAMETER_STRING, "["), ("", T.PARAMETER_STRING, "")])
def test_text_is_read_as_a_parameter_file_reads_it(text, kind, value):
    pv = from_python(parse_text(text))
    assert pv.type == kind
    assert to_python(pv) == value


def test_an_integer_widens_to_the_declared_double_and_nothing_else_does():
    pv = from_python(3, T.PARAMETER_DOUBLE)
    assert pv.type == T.PARAMETER_DOUBLE and isinstance(to_python(pv), float)
    pv = from_python([1, 2], T.PARAMETER_DOUBLE_ARRAY)
    assert pv.type == T.PARAMETER_DOUBLE_ARRAY and to_python(pv) == [1.0, 2.0]
    assert from_python([], T.PARAMETER_DOUBLE_ARRAY).type == T.PARAMETER_DOUBLE_ARRAY
    # no narrowing: a double for an integer stays a double (the node refuses it)
    assert from_python(2.5, T.PARAMETER_INTEGER).type == T.PARAMETER_DOUBLE
    assert from_python("1", T.PARAMETER_DOUBLE).type == T.PARAMETER_STRING


@pytest.mark.parametrize("value", [[1, "a"], {"a": 1}])
def test_no_parameter_holds_a_mixed_list_or_a_mapping(value):
    with pytest.raises(ValueError):
        from_python(value)


def test_a_parameter_file_reads_back_to_the_same_values_and_types(tmp_path):
    flat = {"lqr.R": 1.0, "lqr.Q": [1.0, 0.0], "catch.theta": 0.3, "n": 4, "flag": False,
            "name": "zoh", "looks_like_number": "1e-06", "looks_like_bool": "y",
            "inf": math.inf, "minus_inf": -math.inf, "empty": ""}
    path = tmp_path / "p.yaml"
    path.write_text(parameter_file("/furuta_controller", flat))
    back = load_yaml_parameters([path], "furuta_controller")
    assert back == flat
    assert {k: type(v) for k, v in back.items()} == {k: type(v) for k, v in flat.items()}
    assert "lqr:\n      Q:" in path.read_text()       # nested at the dots, as ROS files are


def test_nested_splits_every_dot():
    assert nested({"a.b.c": 1, "a.d": 2, "e": 3}) == {"a": {"b": {"c": 1}, "d": 2}, "e": 3}


def test_message_to_dict_keeps_field_order_nesting_and_truncates():
    msg = JointState(name=["theta", "phi"], position=[1.0, 2.0], velocity=[0.5] * 200)
    msg.header.stamp.sec = 3
    data = message_to_dict(msg, truncate=128)
    assert list(data) == ["header", "name", "position", "velocity", "effort"]
    assert data["header"]["stamp"] == {"sec": 3, "nanosec": 0}
    assert data["position"] == [1.0, 2.0]
    assert len(data["velocity"]) == 129 and data["velocity"][-1] == "..."
    assert len(message_to_dict(msg, truncate=None)["velocity"]) == 200
    assert message_to_dict(msg, arrays=False)["position"].startswith("<sequence type: ")
    assert message_to_dict(msg, strings=False)["header"]["frame_id"] == "<string length: <0>>"


def test_field_of_and_csv_line():
    msg = Float64MultiArray(data=[1.0, 2.5])
    msg.layout.dim = [MultiArrayDimension(label="u", size=2, stride=2)]
    data = message_to_dict(msg)
    assert field_of(data, "layout.dim") == [{"label": "u", "size": 2, "stride": 2}]
    assert csv_line(field_of(data, "data")) == "1.0,2.5"
    with pytest.raises(TopicToolError, match="no field 'nope'"):
        field_of(data, "layout.nope")


def test_message_class_by_its_ros_name():
    assert message_class("sensor_msgs/msg/JointState") is JointState
    assert message_class("std_msgs/Float64MultiArray") is Float64MultiArray
    for bad in ("JointState", "no_such_pkg/msg/X", "sensor_msgs/msg/NoSuch", "a/srv/B"):
        with pytest.raises(TopicToolError):
            message_class(bad)


def test_rate_window_statistics_against_their_closed_form():
    window = RateWindow(window=3)
    assert window.stats() is None
    for t in (0.0, 0.01, 0.03, 0.06, 0.10):       # intervals 0.01, 0.02, 0.03, 0.04
        window.add(t)
    stats = window.stats()                         # the last three: 0.02, 0.03, 0.04
    assert stats["window"] == 3 and window.count == 5
    assert stats["rate_hz"] == pytest.approx(1 / 0.03)
    assert stats["min_s"] == pytest.approx(0.02) and stats["max_s"] == pytest.approx(0.04)
    assert stats["std_s"] == pytest.approx(math.sqrt(2 / 3) * 0.01)
    assert rate_text(stats).splitlines() == [
        "average rate: 33.333", "\tmin: 0.020s max: 0.040s std dev: 0.00816s window: 3"]
    with pytest.raises(TopicToolError):
        RateWindow(0)
