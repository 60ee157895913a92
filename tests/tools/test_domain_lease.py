"""Domain leases: exclusive while held, and never the same id twice in a row."""

from usv_tools.domain_lease import DOMAIN_IDS, lease_domain


def test_a_held_id_is_not_leased_again_and_a_released_one_is_not_reused_next():
    first = lease_domain('test first')
    second = lease_domain('test second')
    assert second.domain_id != first.domain_id
    first_id = first.domain_id
    first.release()
    second.release()
    # Released, the first id is free again, but the next lease moves on round the range.
    third = lease_domain('test third')
    try:
        assert third.domain_id not in (first_id, second.domain_id)
        assert third.domain_id in DOMAIN_IDS
    finally:
        third.release()
