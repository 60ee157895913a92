"""Formation files and YAML text: a valid formation, or a FormationError naming the field.

Or the file; nothing else ever escapes the core.
"""

import math

from fuzz_strategies import broken_formations
from fuzz_strategies import formation_mappings
from fuzz_strategies import yaml_values
from hypothesis import given
from hypothesis import strategies as st
import pytest
from usv_formation.formation import FormationError
from usv_formation.formation import LEADER
from usv_formation.formation import load_formation
from usv_formation.formation import make_formation
from usv_formation.formation import MAX_TEXT_BYTES
from usv_formation.formation import parse_formation
from usv_formation.formation import parse_formation_text
import yaml


def assert_valid(formation):
    """Check the invariants of a built formation, and the core's check once more."""
    assert formation.vessels[0].role == LEADER
    assert [v.role for v in formation.vessels].count(LEADER) == 1
    seen = set()
    for vessel in formation.vessels:
        assert vessel.follow is None or vessel.follow in seen  # topological order
        seen.add(vessel.id)
    assert all(math.isfinite(v) for v in formation.initial_state().ravel())
    assert make_formation(formation.name, formation.vessels, formation.goal) == formation


def assert_same(first, second):
    """Equal up to the rounding of the degree <-> radian conversions of a round trip."""
    assert (first.name, first.ids) == (second.name, second.ids)
    for a, b in zip(first.vessels, second.vessels):
        assert (a.role, a.follow) == (b.role, b.follow)
        for field in ('x', 'y', 'speed', 'heading', 'distance', 'angle'):
            va, vb = getattr(a, field), getattr(b, field)
            assert va == vb or math.isclose(va, vb, rel_tol=1e-12, abs_tol=1e-12), field
    assert first.goal == second.goal


def refused(call, *args):
    """Return the FormationError message of ``call(*args)``; fail if it is accepted."""
    with pytest.raises(FormationError) as error:
        call(*args)
    message = str(error.value)
    assert '\n' not in message.split(': not valid YAML:')[0]  # one line before YAML's own text
    return message


@given(formation_mappings())
def test_a_valid_formation_is_accepted_and_round_trips(mapping):
    formation = parse_formation(mapping, 'fuzz.yaml')
    assert_valid(formation)
    assert sorted(formation.ids) == sorted(v['id'] for v in mapping['vessels'])
    again = parse_formation(formation.to_mapping(), 'fuzz.yaml')
    assert_same(formation, again)
    assert_valid(again)
    # Through YAML text as a file holds it.
    assert_same(formation, parse_formation_text(yaml.safe_dump(formation.to_mapping()),
                                                'fuzz.yaml'))


@given(broken_formations())
def test_a_broken_formation_is_refused_naming_the_field(case):
    mapping, words = case
    message = refused(parse_formation, mapping, 'broken.yaml')
    assert message.startswith('broken.yaml: ')
    assert any(word in message for word in words), (words, message)
    assert len(message) < 2000


@given(yaml_values)
def test_any_plain_data_is_refused_or_valid(value):
    try:
        assert_valid(parse_formation(value, 'data.yaml'))
    except FormationError as error:
        assert str(error).startswith('data.yaml: ')
        assert len(str(error)) < 2000


@given(st.one_of(
    st.text(max_size=200),
    yaml_values.map(lambda v: yaml.safe_dump(v, allow_unicode=True)),
    formation_mappings().map(lambda m: yaml.safe_dump(m) + yaml.safe_dump(m)),
    st.integers(1, 20000).map(lambda depth: '[' * depth + ']' * depth),
    st.integers(1, 20000).map(lambda depth: 'a: {' * depth),
    st.integers(1, 3000).map(lambda depth: 'vessels: [{id: usv0, type: leader, position: '
                             + '[' * depth + '0' + ']' * depth + '}]'),
    st.sampled_from(['name: a\nname: b\n', 'a: &x [*x]\n', '!!python/object:os.system x',
                     '--- 1\n--- 2\n', '\ufeffvessels: []', '%YAML 9.9\n---\n',
                     'vessels: [{id: usv0, type: leader, position: [0, 0], position: [1, 1]}]',
                     '? [a]\n: 1', '!!binary AAAA', 'vessels: !!set {a}'])))
def test_any_yaml_text_is_refused_or_valid(text):
    try:
        assert_valid(parse_formation_text(text, 'text.yaml'))
    except FormationError as error:
        assert str(error).startswith('text.yaml: ')


def test_a_key_given_twice_is_refused_naming_it():
    message = refused(parse_formation_text, 'vessels:\n  - {id: usv0, type: leader, position: '
                      '[0, 0], position: [1, 1]}\n', 'twice.yaml')
    assert "found the key 'position' twice" in message


def test_too_long_a_text_is_refused():
    assert 'larger than' in refused(parse_formation_text, '#' * (MAX_TEXT_BYTES + 1), 'big')


@given(st.one_of(st.binary(max_size=300),
                 st.text(max_size=100).map(lambda t: t.encode('utf-16')),
                 formation_mappings().map(lambda m: yaml.safe_dump(m).encode('latin-1')
                                          + b'\xff\xfe')))
def test_any_file_is_refused_naming_it_or_valid(tmp_path_factory, data):
    path = tmp_path_factory.getbasetemp() / 'fuzz-formation.yaml'
    path.write_bytes(data)
    try:
        assert_valid(load_formation(path))
    except FormationError as error:
        assert str(error).startswith(f'{path}: ')


def test_a_path_that_is_no_file_is_refused_naming_it(tmp_path):
    with pytest.raises(IsADirectoryError):
        load_formation(tmp_path)
    with pytest.raises(FileNotFoundError):
        load_formation(tmp_path / 'missing.yaml')
    assert 'not a file name' in refused(load_formation, f'{tmp_path}/a\x00b.yaml')
    big = tmp_path / 'big.yaml'
    big.write_bytes(b'#' * (MAX_TEXT_BYTES + 1))
    assert refused(load_formation, big).startswith(f'{big}: larger than')
