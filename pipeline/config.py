"""Typed stage configs: one frozen dataclass per params section, unknown keys fail loudly."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable


def check_keys(values: dict, known: Iterable[str], section: str) -> None:
    """Raise ValueError naming ``section`` if ``values`` has keys outside ``known``."""
    known = set(known)
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(
            f"unknown keys in params '{section}': {', '.join(unknown)} "
            f"(known: {', '.join(sorted(known))})"
        )


def check_fields(cls: type, values: dict, section: str) -> None:
    """:func:`check_keys` against the fields of the dataclass ``cls``."""
    check_keys(values, (f.name for f in dataclasses.fields(cls)), section)
