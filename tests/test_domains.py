"""ROS domain ids: disjoint shares for pytest-xdist workers, the LPV_ROS_DOMAIN_IDS variable."""

import os

import pytest

from lpv_design.errors import LPVError
from sim_nodes.domains import (ENV, USABLE_DOMAIN_IDS, default_domain_id, domain_ids, format_ids,
                               worker_share)


def test_usable_ids_keep_fast_dds_ports_out_of_the_ephemeral_range():
    # Fast DDS default ports: PB 7400 + DG 250 * id, + d0..d3 (0, 10, 1, 11) + 2 * participant
    for d in USABLE_DOMAIN_IDS:
        lo, hi = 7400 + 250 * d, 7400 + 250 * d + 11 + 2 * 50
        assert hi < 32768 or lo > 60999, d
    assert 0 not in USABLE_DOMAIN_IDS and len(USABLE_DOMAIN_IDS) == 119


@pytest.mark.parametrize("count", [1, 2, 3, 4, 8])
def test_worker_shares_are_disjoint_and_cover_every_id(count):
    shares = [worker_share(i, count) for i in range(count)]
    flat = [d for s in shares for d in s]
    assert sorted(flat) == sorted(USABLE_DOMAIN_IDS) and len(set(flat)) == len(flat)
    for i, share in enumerate(shares):
        env = {ENV: format_ids(share)}
        assert domain_ids(env) == share
        # every offset a harness uses stays inside the worker's share
        assert {default_domain_id(k, env) for k in range(200)} == set(share)


def test_two_workers_never_pick_the_same_id():
    a, b = ({ENV: format_ids(worker_share(i, 2))} for i in range(2))
    ids_a = {default_domain_id(k, a) for k in range(100)}
    ids_b = {default_domain_id(k, b) for k in range(100)}
    assert not ids_a & ids_b


def test_this_process_uses_its_share():
    """Under pytest-xdist, this worker's ids (and ROS_DOMAIN_ID) are its share only."""
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if not worker:
        assert domain_ids() == USABLE_DOMAIN_IDS
        return
    share = worker_share(int(worker[2:]), int(os.environ["PYTEST_XDIST_WORKER_COUNT"]))
    assert domain_ids() == share
    assert int(os.environ["ROS_DOMAIN_ID"]) in share


@pytest.mark.parametrize("value, needle", [("1-x", "'1-x' is not an id"),
                                           ("0", "bad: [0]"), ("100-110", "bad: [102"),
                                           (",", "is not an id")])
def test_bad_variable_is_named(value, needle):
    with pytest.raises(LPVError, match=ENV) as e:
        domain_ids({ENV: value})
    assert needle in str(e.value)


def test_format_round_trip():
    assert format_ids([1, 2, 3, 7, 215, 216]) == "1-3,7,215-216"
    assert domain_ids({ENV: "1-3,7,215-216"}) == (1, 2, 3, 7, 215, 216)
