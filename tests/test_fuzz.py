"""Hostile input, generated: shipped missions with a leaf changed to a value of any kind, a key
dropped or added, and `--set` options from pieces, give a mission or one MissionError line naming
the source — never another exception (hypothesis draws the cases, derandomized so every run tries
the same ones)."""

from __future__ import annotations

import copy
from collections.abc import Iterator
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nsbcontrol.errors import MissionError
from nsbcontrol.mission import example_names, example_text, loads_mission, parse_mission
from nsbcontrol.studies import parse_set

NAMES = [n for n in example_names() if n != "grid_10000"]
TEXTS = {n: example_text(n) for n in NAMES}
VALUES = st.one_of(
    st.booleans(), st.none(), st.integers(-(10**15), 10**15),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=300),
    st.lists(st.one_of(st.integers(-5, 5), st.floats(-1e3, 1e3), st.booleans()), max_size=4),
    st.dictionaries(st.text(max_size=6), st.integers(-3, 3), max_size=2),
)
SETTINGS = settings(max_examples=300, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _paths(node: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Every key path of a YAML document, leaves and inner nodes."""
    if path:
        yield path
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*path, k))
    elif isinstance(node, list):
        for k, v in enumerate(node):
            yield from _paths(v, (*path, k))


def _one_line(exc: MissionError, source: str) -> None:
    text = str(exc)
    assert "\n" not in text and text.startswith(source), text


@given(name=st.sampled_from(NAMES), data=st.data())
@SETTINGS
def test_a_mission_with_one_change_of_any_kind_is_a_mission_or_one_line(name: str, data: st.DataObject) -> None:
    doc = yaml.safe_load(TEXTS[name])
    paths = list(_paths(doc))
    path = data.draw(st.sampled_from(paths))
    how = data.draw(st.sampled_from(["replace", "drop", "add"]))
    mutated = copy.deepcopy(doc)
    parent = mutated
    for key in path[:-1]:
        parent = parent[key]
    if how == "replace":
        parent[path[-1]] = data.draw(VALUES)
    elif how == "drop":
        del parent[path[-1]]
    elif isinstance(parent, dict):
        parent[data.draw(st.text(min_size=1, max_size=12))] = data.draw(VALUES)
    else:
        parent.append(data.draw(VALUES))
    try:
        text = yaml.safe_dump(mutated, allow_unicode=True)
    except yaml.YAMLError:
        return
    try:
        loads_mission(text, "fuzzed.yaml")
    except MissionError as exc:
        _one_line(exc, "fuzzed.yaml")


@given(name=st.sampled_from(NAMES), data=st.data())
@SETTINGS
def test_a_set_option_from_pieces_is_a_mission_or_one_line(name: str, data: st.DataObject) -> None:
    doc = yaml.safe_load(TEXTS[name])
    paths = [".".join(map(str, p)) for p in _paths(doc)]
    path = data.draw(st.one_of(st.sampled_from(paths), st.text(max_size=40)))
    value = data.draw(st.one_of(st.text(max_size=400), st.sampled_from(
        ["true", "1e12", "-1", "[1, 2, 3]", "&a [*a]", "{a: 1}", "nan", ".inf", "~", "0x10", "'x'"])))
    option = f"{path}={value}"
    try:
        setting = parse_set(option)
        data_ = yaml.safe_load(TEXTS[name])
        from nsbcontrol.studies.variants import apply

        parse_mission(apply(data_, [(setting, setting.values[0] if setting.values else None)]),
                      f"--set {setting.path}")
    except MissionError as exc:
        assert "\n" not in str(exc)
    except IndexError:
        pytest.fail(f"--set {option!r}: IndexError")


def test_a_key_that_is_not_printable_text_is_named_on_one_line() -> None:
    """An unknown key holding a newline or a tab is quoted where the message names the field."""
    for key in ("\n", "a\tb", "x\ny"):
        with pytest.raises(MissionError) as caught:
            parse_mission({**yaml.safe_load(TEXTS["paper"]), key: 1}, "odd.yaml")
        _one_line(caught.value, "odd.yaml")
        assert repr(key) in str(caught.value)
