from dataclasses import dataclass, field
from typing import Literal

import pytest

from gcmp.config import config_error, load_config, parse_overrides, save_config, to_dict
from gcmp.errors import ConfigError


@dataclass
class Inner:
    rate: float = 0.5
    names: list[str] = field(default_factory=lambda: ["a"])

    def validate(self):
        if not 0 <= self.rate <= 1:
            raise config_error("inner.rate", f"must be in [0, 1], got {self.rate}")


@dataclass
class Outer:
    seed: int = 0
    mode: Literal["box", "point"] = "box"
    pair: tuple[int, int] = (1, 2)
    path: str | None = None
    inner: Inner = field(default_factory=Inner)


def test_yaml_and_overrides(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("seed: 3\ninner:\n  rate: 1\n")
    cfg = load_config(Outer, path, ["inner.names=[x, y]", "mode=point", "pair=[4, 5]"])
    assert cfg.seed == 3 and cfg.inner.rate == 1.0 and isinstance(cfg.inner.rate, float)
    assert cfg.inner.names == ["x", "y"] and cfg.mode == "point" and cfg.pair == (4, 5)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["sed=1"], "config key 'sed': unknown key"),
        (["inner.rat=1"], "config key 'inner.rat': unknown key"),
        (["seed=abc"], "config key 'seed': expected an integer"),
        (["seed=true"], "config key 'seed': expected an integer"),
        (["mode=boxes"], "config key 'mode': must be one of"),
        (["inner.rate=2"], "config key 'inner.rate': must be in [0, 1]"),
        (["pair=[1]"], "config key 'pair': expected 2 values"),
        (["inner.names=[1]"], "config key 'inner.names[0]': expected a string"),
        (["seed"], "is not of the form key=value"),
    ],
)
def test_bad_values_name_the_key(overrides, message):
    with pytest.raises(ConfigError) as err:
        load_config(Outer, None, overrides)
    assert message in str(err.value)


def test_errors_name_the_file(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("seed: [1\n")
    with pytest.raises(ConfigError, match="bad.yaml"):
        load_config(Outer, path)
    path.write_text("inner: {rate: -1}\n")
    with pytest.raises(ConfigError, match=r"bad.yaml.*inner.rate"):
        load_config(Outer, path)
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(Outer, tmp_path / "missing.yaml")


def test_save_round_trip(tmp_path):
    cfg = load_config(Outer, None, ["seed=7", "path=/x"])
    save_config(cfg, tmp_path / "out.yaml")
    again = load_config(Outer, tmp_path / "out.yaml")
    assert again == cfg and to_dict(again)["inner"] == {"rate": 0.5, "names": ["a"]}


def test_exponent_without_dot_is_a_number():
    cfg = load_config(Outer, None, ["inner.rate=5e-1"])
    assert cfg.inner.rate == 0.5
    with pytest.raises(ConfigError, match="expected a number"):
        load_config(Outer, None, ["inner.rate=abc"])


def test_parse_overrides_nested():
    assert parse_overrides(["a.b=1", "a.c=x", "d=[1, 2]"]) == {"a": {"b": 1, "c": "x"}, "d": [1, 2]}


def test_overrides_may_stand_among_flags():
    import argparse

    from gcmp.config import parse_args_with_overrides

    parser = argparse.ArgumentParser()
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--out")
    parser.add_argument("overrides", nargs="*")
    args = parse_args_with_overrides(parser, ["a=1", "--resume", "b=2", "--out", "x", "c.d=3"])
    assert args.resume and args.out == "x" and args.overrides == ["a=1", "b=2", "c.d=3"]
    with pytest.raises(SystemExit):
        parse_args_with_overrides(parser, ["a=1", "--bogus"])
    with pytest.raises(SystemExit):
        parse_args_with_overrides(parser, ["a=1", "--out", "x", "plainword"])


@dataclass
class WithOn:
    on: str = "projector"


def test_a_yaml_boolean_key_gets_a_hint(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("on: encoder\n")  # YAML 1.1: the key is True
    with pytest.raises(ConfigError, match="YAML reads the key 'on' as a boolean, quote it"):
        load_config(WithOn, path)
    path.write_text("'on': encoder\n")
    assert load_config(WithOn, path).on == "encoder"
