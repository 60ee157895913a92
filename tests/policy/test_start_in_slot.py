"""The start-in-slot benchmark reruns a formation with followers moved into their slots."""

import json
import math
import os

from _benchmarks import load_benchmark
import numpy as np
import pytest
from usv_formation import metrics
from usv_formation.formation import load_formation

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
start_in_slot = load_benchmark('start_in_slot')
VEE9 = os.path.join(ROOT, 'params', 'formations', 'vee9.yaml')


def start_offsets(formation):
    """Return every follower's start offset from its slot (m), followers in array order."""
    distance_error, angle_error = metrics.follower_errors(formation, formation.initial_state())
    distance = np.array([vessel.distance for vessel in formation.followers])
    # The chord between the slot and a point at the same bearing error and distance.
    actual = distance + distance_error
    return np.sqrt(distance ** 2 + actual ** 2 - 2 * distance * actual * np.cos(angle_error))


def test_all_but_one_in_their_slots_keeps_that_ones_offset_alone():
    formation = load_formation(VEE9)
    offsets = start_offsets(formation)
    assert (offsets > 4.0).all()
    ids = [vessel.id for vessel in formation.followers]
    for index, vessel_id in enumerate(ids):
        moved = start_in_slot.moved_into_slots(formation, set(ids) - {vessel_id}, True)
        expected = np.where(np.arange(len(ids)) == index, offsets, 0.0)
        np.testing.assert_allclose(start_offsets(moved), expected, atol=1e-9)
    everyone = start_in_slot.moved_into_slots(formation, set(ids), True)
    np.testing.assert_allclose(start_offsets(everyone), 0.0, atol=1e-9)


def test_only_one_in_its_slot_leaves_every_other_where_the_file_has_it():
    formation = load_formation(VEE9)
    moved = start_in_slot.moved_into_slots(formation, {'usv3'}, False)
    for before, after in zip(formation.vessels, moved.vessels):
        assert after.heading == before.heading and after.speed == before.speed
        assert ((after.x, after.y) == (before.x, before.y)) == (after.id != 'usv3')
    ahead = formation.vessel('usv1')
    usv3 = moved.vessel('usv3')
    assert math.hypot(usv3.x - ahead.x, usv3.y - ahead.y) == pytest.approx(usv3.distance)


def test_the_report_has_the_file_and_two_starts_per_follower(tmp_path):
    out = tmp_path / 'starts.json'
    assert start_in_slot.main(['--formation', VEE9, '--follower', 'usv7', '--goal', '50,450',
                               '--json', str(out)]) == 0
    report = json.loads(out.read_text())
    labels = [line['start'] for line in report['starts']]
    assert labels[0] == 'file' and len(labels) == 17
    assert 'only usv1' in labels and 'all but usv8' in labels
    for line in report['starts']:
        goal, = line['goals']
        assert goal['reached'] and goal['goal'] == [50.0, 450.0]
        assert set(goal['follower']) >= {'mean_abs_distance_error_m', 'mean_abs_angle_error_deg'}


def test_an_unknown_follower_is_an_error_that_names_it(tmp_path, capsys):
    assert start_in_slot.main(['--formation', VEE9, '--follower', 'usv42',
                               '--json', str(tmp_path / 'x.json')]) == 2
    assert 'usv42' in capsys.readouterr().err
