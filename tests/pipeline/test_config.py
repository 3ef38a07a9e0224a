"""Stage configs reject unknown keys, naming the section and the known keys."""

from dataclasses import dataclass

import pytest

from pipeline.config import check_fields, check_keys


@dataclass(frozen=True)
class Example:
    epochs: int = 1
    seed: int = 0


def test_known_keys_pass_and_unknown_keys_name_the_section():
    check_fields(Example, {"epochs": 3}, "train")
    with pytest.raises(
        ValueError, match=r"unknown keys in params 'train': epoch \(known: epochs, seed\)"
    ):
        check_fields(Example, {"epoch": 3}, "train")
    with pytest.raises(ValueError, match="'collect': atempts"):
        check_keys({"atempts": 1}, {"attempts"}, "collect")
