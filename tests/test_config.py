import enum
from dataclasses import dataclass

import pytest

from fdi._config import from_dict, read_toml, to_dict
from fdi.errors import ConfigError, FdiError


class Color(enum.Enum):
    RED = "red"
    BLUE = "blue"


@dataclass(frozen=True)
class Inner:
    gain: float
    color: Color = Color.RED

    def __post_init__(self) -> None:
        if self.gain < 0:
            raise ConfigError(f"must be >= 0, got {self.gain}", key="gain")


@dataclass(frozen=True)
class Outer:
    name: str
    count: int = 1
    pair: tuple[float, float] = (0.0, 0.0)
    inner: Inner = Inner(1.0)
    items: tuple[Inner, ...] = ()
    maybe: float | None = None


def test_round_trip_and_types():
    data = {
        "name": "a",
        "count": 3,
        "pair": [1, 2.5],
        "inner": {"gain": 2, "color": "blue"},
        "items": [{"gain": 0.5}],
        "maybe": 4,
    }
    obj = from_dict(Outer, data, source="f.toml")
    assert obj == Outer("a", 3, (1.0, 2.5), Inner(2.0, Color.BLUE), (Inner(0.5),), 4.0)
    assert isinstance(obj.pair[0], float)
    back = to_dict(obj)
    assert from_dict(Outer, back) == obj


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"name": "a", "colour": 1}, "f.toml: colour: unknown key 'colour'; valid keys: count,"),
        ({"name": "a", "inner": {"gain": 1, "hue": 2}}, "f.toml: inner.hue: unknown key 'hue'"),
        ({"count": 1}, "f.toml: name: required key is missing"),
        ({"name": "a", "count": 1.5}, "f.toml: count: expected an integer, got float 1.5"),
        ({"name": "a", "count": True}, "f.toml: count: expected an integer, got bool True"),
        ({"name": 3}, "f.toml: name: expected str, got int 3"),
        ({"name": "a", "pair": [1]}, "f.toml: pair: expected an array of 2 values, got 1"),
        ({"name": "a", "pair": [1, "x"]}, "f.toml: pair[1]: expected a number, got str 'x'"),
        (
            {"name": "a", "inner": {"gain": 1, "color": "green"}},
            "f.toml: inner.color: unknown value 'green'; valid: 'red', 'blue'",
        ),
        (
            {"name": "a", "items": [{"gain": 1}, {"gain": -1}]},
            "f.toml: items[1].gain: must be >= 0",
        ),
        ({"name": "a", "inner": 3}, "f.toml: inner: expected a table, got int 3"),
    ],
)
def test_errors_name_the_key_path(data, message):
    with pytest.raises(ConfigError) as info:
        from_dict(Outer, data, source="f.toml")
    assert str(info.value).startswith(message)
    assert isinstance(info.value, FdiError) and isinstance(info.value, ValueError)


def test_read_toml_errors(tmp_path):
    with pytest.raises(ConfigError, match="missing.toml: file not found"):
        read_toml(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("a = 1\nb = = 2\n")
    with pytest.raises(ConfigError, match=r"bad.toml: invalid TOML: .*line"):
        read_toml(bad)


def test_plain_copy_equals_deepcopy_and_shares_no_container():
    import copy

    import numpy as np

    from fdi._config import plain_copy

    value = {
        "a": [1, 2.5, {"b": None, "c": (True, "x")}],
        "d": {"e": [[1.0], [2.0]]},
        "f": np.arange(3.0),
    }
    got = plain_copy(value)
    want = copy.deepcopy(value)
    assert got.keys() == want.keys() and got["a"] == want["a"] and got["d"] == want["d"]
    np.testing.assert_array_equal(got["f"], want["f"])
    got["a"][2]["b"] = 1
    got["d"]["e"][0].append(9.0)
    got["f"][0] = 7.0
    assert value["a"][2]["b"] is None and value["d"]["e"][0] == [1.0] and value["f"][0] == 0.0
    assert type(got["a"][2]["c"]) is tuple
