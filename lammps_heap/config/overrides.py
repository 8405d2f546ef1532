"""Dotted setting names (``protocol.theta``): the one way settings are changed.

``--set protocol.theta=40`` on the command line, ``overrides={"protocol.theta": 40}`` in
Python, a sweep's ``[axes]`` and ``[[points]]`` and its ``--set`` on the base all become
``(dotted name, value)`` pairs that :func:`apply_overrides` writes into a TOML-shaped
dict before the configuration is built and validated (lammps_heap.config.settings).
"""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Iterable, Mapping
from typing import Any

from lammps_heap.errors import ConfigError

# Settings that replace one another: setting one drops the other from the base.
ALTERNATIVES = (frozenset({"grains.count", "grains.pile_height"}),)

Overrides = Mapping[str, Any] | Iterable[str] | None


def parse_override(text: str) -> tuple[str, str, Any]:
    """``section.key=value`` -> (section, key, value); value is read as TOML when it can be
    (numbers, booleans, quoted strings), else taken as a bare word."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    section, dot, name = key.partition(".")
    if not sep or not dot or not section or not name:
        raise ConfigError("{overrides|--set}", text, "must look like section.key=value")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return section, name, value


def override_pairs(overrides: Overrides) -> list[tuple[str, Any]]:
    """(dotted name, value) pairs from ``--set`` texts (``"protocol.theta=40"``) or from a
    mapping (``{"protocol.theta": 40}``); None is no override."""
    if overrides is None:
        return []
    if isinstance(overrides, str):
        overrides = [overrides]
    if isinstance(overrides, Mapping):
        pairs = list(overrides.items())
        for name, value in pairs:
            section, dot, key = str(name).partition(".")
            if not dot or not section or not key:
                raise ConfigError(
                    "{overrides|--set}", f"{name}={value!r}", "must look like section.key=value"
                )
        return [(str(name), value) for name, value in pairs]
    out = []
    for text in overrides:
        section, key, value = parse_override(text)
        out.append((f"{section}.{key}", value))
    return out


def alternatives(name: str) -> frozenset[str]:
    """A setting and those it replaces (grains.count and grains.pile_height)."""
    for group in ALTERNATIVES:
        if name in group:
            return group
    return frozenset({name})


def flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """{"protocol": {"theta": [..]}} and {"protocol.theta": [..]} -> {"protocol.theta": [..]}
    (TOML turns an unquoted dotted key into nested tables)."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def apply_overrides(
    data: Mapping[str, Any], pairs: Iterable[tuple[str, Any]], where: str = ""
) -> dict[str, Any]:
    """A copy of the TOML-shaped ``data`` with each ``section.key`` set to its value.

    A setting replaces its alternative from ``data`` (grains.count drops the base's
    grains.pile_height and vice versa); giving both in one set of overrides is refused.
    ``where`` prefixes the table named in an error (``base.`` for a sweep's base).
    """
    out = copy.deepcopy(dict(data))
    given: dict[str, Any] = {}
    for name, value in pairs:
        section, _, key = name.partition(".")
        for other in alternatives(name) - {name}:
            if other in given:
                pile = "grains.pile_height"
                shown = value if name == pile else given[other]
                raise ConfigError(pile, shown, "give grains.count or grains.pile_height, not both")
        given[name] = value
        table = out.setdefault(section, {})
        if not isinstance(table, dict):
            raise ConfigError(f"{where}{section}", table, "must be a table of settings")
        for other in alternatives(name) - {name}:
            other_section, _, other_key = other.partition(".")
            if other_section == section:
                table.pop(other_key, None)
        table[key] = value
    return out
