"""Stage configs reject unknown keys, naming the section and the known keys; the generic loader
checks every value against its field's annotation."""

from dataclasses import dataclass
from typing import Literal

import pytest

from pipeline.config import check_fields, check_keys, load_config


@dataclass(frozen=True)
class Example:
    epochs: int = 1
    seed: int = 0


@dataclass(frozen=True)
class Inner:
    count: int = 1


@dataclass(frozen=True)
class Everything:
    """One field of every annotation :func:`load_config` supports."""

    epochs: int = 1
    learning_rate: float = 1e-3
    augment: bool = True
    channels: str = "rgbd"
    patience: int | None = None
    weights: tuple[float, ...] = (0.5,)
    scenarios: tuple[str, ...] = ("a/1_of_1",)
    bin_size_m: tuple[float, float, float] = (0.3, 0.2, 0.1)
    cell: dict | None = None
    schedule: Literal["constant", "cosine"] = "constant"
    threshold: float | str = 0.75
    inner: Inner = Inner()

    def __post_init__(self) -> None:
        if self.epochs < 1:
            raise ValueError(f"sec epochs must be >= 1, got {self.epochs}")


def test_known_keys_pass_and_unknown_keys_name_the_section():
    check_fields(Example, {"epochs": 3}, "train")
    with pytest.raises(
        ValueError, match=r"unknown keys in params 'train': epoch \(known: epochs, seed\)"
    ):
        check_fields(Example, {"epoch": 3}, "train")
    with pytest.raises(ValueError, match="'collect': atempts"):
        check_keys({"atempts": 1}, {"attempts"}, "collect")


def test_missing_keys_take_the_defaults():
    assert load_config(Everything, {}, "sec") == Everything()
    assert load_config(Example, {"seed": 4}, "train") == Example(epochs=1, seed=4)


def test_every_supported_annotation_loads():
    config = load_config(
        Everything,
        {
            "epochs": 3,
            "learning_rate": 2,
            "augment": False,
            "channels": "depth",
            "patience": 5,
            "weights": [0, 0.25, "1e-1"],
            "scenarios": ["b/2_of_3"],
            "bin_size_m": [1, 0.5, "5e-2"],
            "cell": {"num_objects": 3},
            "schedule": "cosine",
            "threshold": "sweep",
            "inner": {"count": 2},
        },
        "sec",
    )
    assert config == Everything(
        3, 2.0, False, "depth", 5, (0.0, 0.25, 0.1), ("b/2_of_3",), (1.0, 0.5, 0.05),
        {"num_objects": 3}, "cosine", "sweep", Inner(2),
    )  # fmt: skip
    assert type(config.learning_rate) is float and type(config.weights[0]) is float
    assert load_config(Everything, {"patience": None, "cell": None}, "sec").patience is None
    assert load_config(Everything, {"threshold": 0.5}, "sec").threshold == 0.5


def test_yaml_exponents_without_a_dot_are_numbers():
    # PyYAML reads 1e-3 (no dot) as the string '1e-3'.
    assert load_config(Everything, {"learning_rate": "1e-3"}, "sec").learning_rate == 1e-3
    assert load_config(Everything, {"threshold": "7e-1"}, "sec").threshold == 0.7


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"learning_rate": "fast"}, "sec learning_rate must be a number, got 'fast'"),
        ({"learning_rate": True}, "sec learning_rate must be a number, got True"),
        ({"learning_rate": None}, "sec learning_rate must be a number, got None"),
        ({"augment": 1}, "sec augment must be true or false, got 1"),
        ({"augment": "yes"}, "sec augment must be true or false, got 'yes'"),
        ({"epochs": 2.5}, "sec epochs must be an integer, got 2.5"),
        ({"epochs": "3"}, "sec epochs must be an integer, got '3'"),
        ({"epochs": True}, "sec epochs must be an integer, got True"),
        ({"channels": 3}, "sec channels must be a string, got 3"),
        ({"patience": 1.5}, "sec patience must be an integer or null, got 1.5"),
        ({"weights": 0.5}, "sec weights must be a list of numbers, got 0.5"),
        ({"weights": [0.5, "x"]}, r"sec weights\[1\] must be a number, got 'x'"),
        ({"scenarios": "a/1_of_1"}, "sec scenarios must be a list of strings, got 'a/1_of_1'"),
        (
            {"bin_size_m": [0.3, 0.2]},
            r"sec bin_size_m must be a list of 3 numbers, got \[0.3, 0.2\]",
        ),
        ({"cell": ["x"]}, r"sec cell must be a mapping or null, got \['x'\]"),
        ({"schedule": "step"}, r"sec schedule must be one of \('constant', 'cosine'\), got 'step'"),
        ({"threshold": None}, "sec threshold must be a number or a string, got None"),
        ({"inner": 3}, "sec inner must be a mapping, got 3"),
        ({"inner": {"count": "2"}}, "sec.inner count must be an integer, got '2'"),
        ({"inner": {"cont": 2}}, r"unknown keys in params 'sec.inner': cont \(known: count\)"),
        ({"epoch": 3}, r"unknown keys in params 'sec': epoch \(known: augment, bin_size_m, "),
        ({"epochs": 0}, "sec epochs must be >= 1, got 0"),  # __post_init__ still runs
    ],
)
def test_values_that_fit_no_annotation_name_the_section_and_the_field(values, message):
    with pytest.raises(ValueError, match=message):
        load_config(Everything, values, "sec")


def test_a_section_that_is_not_a_mapping_is_refused():
    with pytest.raises(ValueError, match=r"params 'sec' must be a mapping, got \[1\]"):
        load_config(Everything, [1], "sec")


def test_an_unsupported_annotation_is_a_programming_error():
    @dataclass(frozen=True)
    class Odd:
        values: set = frozenset()

    with pytest.raises(TypeError, match="does not support"):
        load_config(Odd, {"values": [1]}, "odd")


def test_a_missing_required_key_is_named_and_json_strings_are_not_numbers():
    @dataclass(frozen=True)
    class Required:
        size_m: float
        count: int = 1

    with pytest.raises(ValueError, match=r"manifest 'm\.json' lacks the key.* size_m"):
        load_config(Required, {"count": 2}, "m.json", kind="manifest")
    assert load_config(Required, {"size_m": "1e-3"}, "sec").size_m == 1e-3
    with pytest.raises(ValueError, match=r"m\.json size_m must be a number, got '1e-3'"):
        load_config(Required, {"size_m": "1e-3"}, "m.json", numbers_from_strings=False)
