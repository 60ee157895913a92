"""Discovery: participants beyond rmw_fastrtps's own 32 on one host, started in any order."""

import random
import sys

from graph_harness import REPO_ROOT
import pytest

pytestmark = pytest.mark.ros

# rmw_fastrtps's LOCALHOST mode announces to participant ids 0..31 only: with 40, the last
# eight never discover each other without usv_graph's profile (8 of 40 lacked 7 names each).
PARTICIPANTS = 40
PROCESSES = 4


def test_forty_participants_started_in_a_shuffled_order_all_discover_each_other(processes):
    names = [f'peer{i}' for i in range(PARTICIPANTS)]
    random.Random(1).shuffle(names)
    share = PARTICIPANTS // PROCESSES
    groups = [names[i * share:(i + 1) * share] for i in range(PROCESSES)]
    # Each process creates its participants in its order, all processes at once: the
    # participant ids are handed out in an interleaved, shuffled order. Each participant
    # must discover every participant of the other processes.
    started = [processes.start([
        sys.executable, str(REPO_ROOT / 'tests/tools/participants.py'), ','.join(mine),
        ','.join(name for name in names if name not in mine)]) for mine in groups]
    others = PARTICIPANTS - share
    for process in started:
        process.wait_for_line(rf'every participant sees all {others}', timeout=120.0)
