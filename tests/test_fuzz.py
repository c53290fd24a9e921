"""Fuzzing the CLI: mutated configs and TOML text never produce a traceback."""

from __future__ import annotations

import copy
import math

import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sephyr.cli import main

BASE = {
    "robot": {"name": "holonomic2d", "radius": 0.2},
    "scenario": {
        "name": "explicit",
        "start": [0.5, 0.5],
        "goal": [4.5, 4.0],
        "obstacles": [
            {"shape": "box", "center": [2.5, 2.2], "size": [0.6, 0.5]},
            {"shape": "circle", "center": [3.5, 3.5], "radius": 0.3},
            {"shape": "polygon", "vertices": [[1, 3], [2, 3], [1.5, 4]]},
        ],
    },
    "transcription": {"name": "multiple_shooting", "N": 6, "horizon": 5.0},
    "hyperplanes": {
        "in_collision": {"backend": "lssvm", "tau": 1000.0},
        "collision_free": {"backend": "qp", "solver": "daqp"},
    },
    "filters": {"broad_phase_ls": 0.15, "broad_phase_qp": 0.15, "trust_region_deg": 5.0},
    "certify": {"refine": 2},
    "solver": {"name": "ipopt", "options": {"max_iter": 25}},
}

values = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.sampled_from([0, -1, 1, 10**18, -(10**18)]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, -1e308, 1e-308, float("nan"), float("inf"), -0.0]),
    st.text(max_size=8),
    st.lists(st.floats(-10, 10), max_size=4),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
)


def _paths(node, prefix=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield prefix + (i,)
            yield from _paths(v, prefix + (i,))


PATHS = list(_paths(BASE))


def _mutate(config, path, action, value):
    node = config
    for p in path[:-1]:
        node = node[p]
    last = path[-1]
    if action == "delete":
        del node[last]
    else:
        node[last] = value


def _run(tmp_path, text: bytes, capsys):
    path = tmp_path / "fuzz.toml"
    path.write_bytes(text)
    code = main(["solve", str(path), "--quiet"])
    err = capsys.readouterr().err
    assert code in (0, 1, 2), (code, err)
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 2:
        assert err.startswith("sephyr: error: ") and len(err.strip()) > 20
    return code


def _toml(config) -> bytes:
    def clean(v):  # tomli_w cannot write None: drop such keys, as a user file could not hold them
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items() if x is not None}
        if isinstance(v, list):
            return [clean(x) for x in v if x is not None]
        return v

    return tomli_w.dumps(clean(config)).encode()


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow]
)
@given(st.sampled_from(PATHS), st.sampled_from(["delete", "replace"]), values)
def test_mutated_configs_never_crash(tmp_path, capsys, path, action, value):
    config = copy.deepcopy(BASE)
    _mutate(config, path, action, value)
    try:
        text = _toml(config)
    except (TypeError, ValueError):
        return  # not representable in TOML
    _run(tmp_path, text, capsys)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow]
)
@given(st.data())
def test_garbled_toml_text_never_crashes(tmp_path, capsys, data):
    text = bytearray(_toml(BASE))
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(text) - 1))
        op = data.draw(st.sampled_from(["delete", "insert", "replace"]))
        byte = data.draw(st.integers(0, 255))
        if op == "delete":
            del text[i]
        elif op == "insert":
            text.insert(i, byte)
        else:
            text[i] = byte
    _run(tmp_path, bytes(text), capsys)


def test_the_unmutated_base_solves(tmp_path, capsys):
    assert _run(tmp_path, _toml(BASE), capsys) == 0
    assert not math.isnan(BASE["robot"]["radius"])
