"""The shared YAML loader and strict model base: YAML 1.2 floats, duplicate keys, strict types, dotted errors."""

from typing import Annotated

import numpy as np
import pydantic
import pytest

from quad_env.schema import ConfigError, StrictModel, parse_yaml, validate


class Inner(StrictModel):
    lr: float = 3e-4
    n: Annotated[int, pydantic.Field(ge=1)] = 4


class Top(StrictModel):
    algo: Inner = Inner()
    flag: bool = False


def test_yaml_12_floats_and_defaults():
    assert parse_yaml("x: 1e-4")["x"] == 1e-4
    top = validate(Top, parse_yaml("algo: {lr: 1e-4}"), "cfg")
    assert top.algo.lr == 1e-4 and top.algo.n == 4 and top.flag is False


def test_duplicate_key_is_an_error():
    with pytest.raises(ConfigError, match="duplicate key 'a'"):
        parse_yaml("a: 1\na: 2")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("algo: {lr: '1e-4'}", "algo.lr: Input should be a valid number"),
        ("flag: 'no'", "flag: Input should be a valid boolean"),
        ("algo: {n: '3'}", "algo.n: Input should be a valid integer"),
        ("algo: {n: 0}", "algo.n: Input should be greater than or equal to 1"),
        ("algo: {bogus: 1}", "algo.bogus: unknown key; valid keys: lr, n"),
    ],
)
def test_errors_name_the_dotted_key(text, message):
    with pytest.raises(ConfigError, match=message):
        validate(Top, parse_yaml(text), "cfg")


def test_checked_scalars_refuse_what_they_would_otherwise_convert():
    from quad_env.schema import flag, non_negative, number, positive, real

    assert real("x", 2, 0.0, 3.0) == 2.0 and isinstance(real("x", np.float32(0.5), 0.0, 1.0), float)
    assert number("x", float("inf")) == float("inf")
    for bad in ("2", True, 1j, None):
        with pytest.raises(ValueError, match=r"x must be a number in \[0, 3\] m, got"):
            real("x", bad, 0.0, 3.0, "m")
    with pytest.raises(ValueError, match="x must be finite, got nan"):
        real("x", float("nan"))
    with pytest.raises(ValueError, match=r"x must lie in \[0, 3\] m, got 4.0"):
        real("x", 4, 0.0, 3.0, "m")
    assert positive("eta", 8, "rad/s") == 8.0 and non_negative("ki", 0.0, "1/s", high=100.0) == 0.0
    for bad in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match=rf"eta must lie in \(0, inf\) rad/s, got {bad}"):
            positive("eta", bad, "rad/s")
    with pytest.raises(ValueError, match=r"eta must be a number in \(0, inf\), got True \(bool\)"):
        positive("eta", True)
    with pytest.raises(ValueError, match=r"c must lie in \(0, 10\] Hz, got 11.0"):
        positive("c", 11, "Hz", high=10.0)
    with pytest.raises(ValueError, match=r"t must lie in \[0, inf\) s, got -1.0"):
        non_negative("t", -1, "s")
    assert flag("on", np.bool_(True)) is True
    with pytest.raises(ValueError, match="on must be True or False, got 'no'"):
        flag("on", "no")


def test_a_policy_is_built_by_from_env_else_by_calling_the_factory():
    from quad_env.schema import build_from_env

    class Controller:
        @classmethod
        def from_env(cls, env, **kwargs):
            return ("from_env", env, kwargs)

    assert build_from_env(Controller, "env", {"eta": 2.0}) == ("from_env", "env", {"eta": 2.0})
    assert build_from_env(lambda env, **kwargs: ("factory", env, kwargs), "env") == ("factory", "env", {})
