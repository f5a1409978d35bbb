"""The shards of one sweep sharing its work (bench/shards.py): a group is claimed by one
shard only, also when several race for it; a missing shard's cells are those it claimed and
those of its deal that no shard claimed."""
import multiprocessing

import pytest

from bench.shards import (CLAIMS, Claims, claimed, data_groups, group_digest, shard_cells,
                          shard_groups)

CELLS = [([f"method={m}", "dataset=grid", f"dataset.noise={n}"], 4, False)
         for n in (0.1, 0.5, 2, 6, 8, 10) for m in ("weak", "para")]


def claims_folder(sweep):
    (sweep / CLAIMS).mkdir()
    return sweep / CLAIMS


def test_the_first_shard_to_claim_a_group_holds_it_and_keeps_it_on_resume(tmp_path):
    folder = claims_folder(tmp_path)
    a, b = Claims(folder, 0), Claims(folder, 1)
    group, other = data_groups(CELLS)[:2]
    assert claimed(tmp_path) == {}
    assert a.take(group)
    assert not b.take(group)  # held by shard 0
    assert a.take(group)  # shard 0 resumed: still its own
    assert b.take(other) and not a.take(other)
    assert claimed(tmp_path) == {group_digest(group): 0, group_digest(other): 1}
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        [group_digest(group), group_digest(other)])  # no temporary names left behind


def _take_all(folder, shard, order, queue):
    claims = Claims(folder, shard)
    groups = data_groups(CELLS)
    queue.put((shard, [k for k in order if claims.take(groups[k])]))


def test_shards_racing_for_the_same_groups_take_each_exactly_once(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    n = len(data_groups(CELLS))
    orders = [list(range(n)), list(range(n))[::-1], list(range(0, n, 2)) + list(range(1, n, 2)),
              list(range(n))]
    folder = claims_folder(tmp_path)
    procs = [ctx.Process(target=_take_all, args=(folder, s, order, queue))
             for s, order in enumerate(orders)]
    for p in procs:
        p.start()
    taken = dict(queue.get(timeout=60) for _ in procs)
    for p in procs:
        p.join(timeout=60)
    every = sorted(k for ks in taken.values() for k in ks)
    assert every == list(range(n))  # each group once, none lost
    groups = data_groups(CELLS)
    assert claimed(tmp_path) == {group_digest(groups[k]): s for s, ks in taken.items()
                                 for k in ks}


@pytest.mark.parametrize("shards", [2, 3])
def test_a_missing_shards_cells_are_its_claims_and_its_unclaimed_deal(shards):
    groups = data_groups(CELLS)
    deal = {s: shard_cells(CELLS, shards, s) for s in range(shards)}
    assert shard_groups(CELLS, shards, 1, {}) == deal[1]  # no claims: its deal
    # shard 0 took over the last of shard 1's groups; shard 1 claimed one of shard 0's
    stolen, borrowed = deal[1][-1], deal[0][0]
    claims = {group_digest(stolen): 0, group_digest(borrowed): 1}
    assert shard_groups(CELLS, shards, 1, claims) == [
        g for g in groups if g == borrowed or (g in deal[1] and g != stolen)]
    assert shard_groups(CELLS, shards, 0, claims) == [
        g for g in groups if g == stolen or (g in deal[0] and g != borrowed)]
