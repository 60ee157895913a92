"""Leader succession, re-attachment further down, and the bounds of slots and positions."""

import math

from _paths import formation_file
import pytest
from usv_formation.formation import (FormationError, load_formation, natural_key,
                                     parse_formation, VesselSpec)
import yaml


def links(formation):
    """``[(id, role, follow)]`` in array order."""
    return [(v.id, v.role, v.follow) for v in formation.vessels]


def test_natural_order_puts_usv2_before_usv10():
    assert sorted(['usv10', 'usv2', 'usv1', 'a3', 'usv02x'], key=natural_key) == [
        'a3', 'usv1', 'usv2', 'usv02x', 'usv10']


def test_the_lowest_first_rank_id_succeeds_and_the_other_first_rank_moves_onto_it():
    case3 = load_formation(formation_file('case3'))
    assert case3.successor() == 'usv1'
    after = case3.without_leader()
    # usv1 leads where it is; usv3 stays on it; usv2 keeps its right side of the new leader,
    # which usv3 held: so usv2 takes the left one.
    assert links(after) == [
        ('usv1', 'leader', None), ('usv2', 'left', 'usv1'), ('usv3', 'right', 'usv1'),
        ('usv4', 'left', 'usv3'), ('usv5', 'right', 'usv3')]
    promoted = after.vessel('usv1')
    assert (promoted.x, promoted.y, promoted.distance, promoted.angle) == (
        220.0, 220.0, None, None)
    assert after.goal == case3.goal


def test_natural_order_decides_between_first_rank_ids():
    case1 = load_formation(formation_file('case1'))
    renamed = parse_formation({'name': 'n', 'vessels': [
        dict(e, id={'usv1': 'usv10', 'usv2': 'usv2'}.get(e['id'], e['id']))
        for e in case1.to_mapping()['vessels']]})
    assert renamed.successor() == 'usv2'
    assert links(renamed.without_leader()) == [('usv2', 'leader', None),
                                               ('usv10', 'left', 'usv2')]


def test_a_succession_list_names_the_successor_and_others_go_further_down():
    mapping = load_formation(formation_file('case3')).to_mapping()
    mapping['succession'] = ['usv3', 'usv2']
    case3 = parse_formation(mapping, 'mine.yaml')
    assert case3.successor() == 'usv3'
    after = case3.without_leader()
    # usv3 keeps usv4 and usv5, so usv1 and usv2 find their slots below it, breadth first:
    # usv1 (left) on usv4, usv2 (right) on usv4's right.
    assert links(after) == [
        ('usv3', 'leader', None), ('usv4', 'left', 'usv3'), ('usv5', 'right', 'usv3'),
        ('usv1', 'left', 'usv4'), ('usv2', 'right', 'usv4')]
    assert after.succession == ('usv2',)
    assert parse_formation(after.to_mapping()) == after
    assert after.without_leader().leader.id == 'usv2'


@pytest.mark.parametrize('succession, words', [
    (['usv0'], "'usv0' is not a follower"), (['usv9'], "'usv9' is not a follower"),
    (['usv1', 'usv1'], "'usv1' is listed twice"), ('usv1', 'expected a list')])
def test_a_bad_succession_names_the_field(tmp_path, succession, words):
    mapping = load_formation(formation_file('case1')).to_mapping()
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump({**mapping, 'succession': succession}))
    with pytest.raises(FormationError, match=f"{path}: field 'succession': .*{words}"):
        load_formation(path)


def test_removing_a_follower_drops_it_from_the_succession():
    mapping = load_formation(formation_file('case3')).to_mapping()
    case3 = parse_formation({**mapping, 'succession': ['usv3', 'usv1']})
    assert case3.without_vessel('usv3').succession == ('usv1',)


def test_a_lone_leader_has_no_successor():
    case1 = load_formation(formation_file('case1'))
    alone = case1.without_vessel('usv1').without_vessel('usv2')
    assert alone.successor() is None
    with pytest.raises(FormationError, match="'usv0'.*no follower to promote"):
        alone.without_leader()


@pytest.mark.parametrize('distance', [1000.0001, 1e9])
def test_slots_beyond_a_kilometre_are_refused_in_files_and_edits(tmp_path, distance):
    case1 = load_formation(formation_file('case1'))
    with pytest.raises(FormationError, match=r"'usv1'.*'distance'.*\(0, 1000\] m"):
        case1.with_slot('usv1', distance, 1.0)
    with pytest.raises(FormationError, match=r"'usv9'.*'distance'"):
        case1.with_vessel(VesselSpec('usv9', 'left', 0.0, 0.0, follow='usv1',
                                     distance=distance, angle=1.0))
    assert case1.with_slot('usv1', 1000.0, 1.0).vessel('usv1').distance == 1000.0
    mapping = case1.to_mapping()
    mapping['vessels'][1]['distance'] = distance
    path = tmp_path / 'far.yaml'
    path.write_text(yaml.safe_dump(mapping))
    with pytest.raises(FormationError, match=f"{path}: vessel 'usv1': field 'distance'"):
        load_formation(path)


def test_positions_beyond_100_km_are_refused(tmp_path):
    case1 = load_formation(formation_file('case1'))
    with pytest.raises(FormationError, match="'usv9'.*field 'y'.*100000 m"):
        case1.with_vessel(VesselSpec('usv9', 'left', 0.0, 5e8, follow='usv1', distance=30.0,
                                     angle=math.radians(150)))
    mapping = case1.to_mapping()
    mapping['vessels'][0]['position'] = [-1e6, 0.0]
    path = tmp_path / 'far.yaml'
    path.write_text(yaml.safe_dump(mapping))
    with pytest.raises(FormationError, match=f"{path}: vessel 'usv0': field 'position'"):
        load_formation(path)
