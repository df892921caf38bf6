"""geloc.Plan and geloc.BatchSampler: rank slices, equal batch counts, exact resume."""

import pickle

import pytest

geloc = pytest.importorskip("geloc")
from test_py_common import GLOBAL_BATCH, MIX_DUST3R, plan, synthetic_set  # noqa: E402


def test_plan_sizes_and_sources():
    p = plan()
    assert len(p) == 20  # rows of the pair table
    assert p.global_batch == GLOBAL_BATCH
    # 24 co3d draws + 2 x 10 scannetpp draws = 44 -> floor(44 / 8) = 5 steps.
    assert p.steps(0) == 5 and p.steps(1) == 5
    assert p.seed == 5
    keys = {p.pair_keys(i)[0] for i in range(len(p))}
    assert keys == {"co3d", "scannetpp"}
    with pytest.raises(IndexError):
        p.pair_keys(20)


def test_ranks_disjoint_covering_equal_counts():
    p = plan()
    for epoch in (0, 1):
        full = [p.rank_positions(epoch, s, 0, 1) for s in range(p.steps(epoch))]
        assert sorted(x for b in full for x in b) == list(range(5 * GLOBAL_BATCH))
        for world in (1, 2, 4):
            samplers = [geloc.BatchSampler(p, rank=r, world=world) for r in range(world)]
            for s in samplers:
                s.set_epoch(epoch)
            assert {len(s) for s in samplers} == {p.steps(epoch)}
            assert {len(list(s)) for s in samplers} == {p.steps(epoch)}
            for step in range(p.steps(epoch)):
                parts = [p.rank_positions(epoch, step, r, world) for r in range(world)]
                assert all(len(x) == GLOBAL_BATCH // world for x in parts)
                merged = [x for part in parts for x in part]
                assert merged == full[step]  # disjoint, covering, in order
                # Indices regroup the same way; one bucket per global batch.
                idx = [s.batch(step) for s in samplers]
                whole = geloc.BatchSampler(p, 0, 1, epoch).batch(step)
                assert [x for part in idx for x in part] == whole
                assert len({short for _, short in whole}) == 1


def test_epochs_differ_and_are_reproducible():
    p = plan()
    e0 = list(geloc.BatchSampler(p, epoch=0))
    e1 = list(geloc.BatchSampler(p, epoch=1))
    assert e0 != e1
    assert e0 == list(geloc.BatchSampler(plan(), epoch=0))


def test_resume_equals_uninterrupted():
    p = plan()
    for world in (1, 2):
        for r in range(world):
            full = geloc.BatchSampler(p, r, world)
            full.set_epoch(3)
            whole = list(full)
            s = geloc.BatchSampler(p, r, world)
            s.set_epoch(3)
            it = iter(s)
            head = [next(it), next(it)]
            state = s.state_dict(2)
            assert state["step"] == 2 and state["epoch"] == 3
            t = geloc.BatchSampler(plan(), r, world)
            t.load_state_dict(pickle.loads(pickle.dumps(state)))
            assert len(t) == len(whole) - 2
            assert head + list(t) == whole


def test_resume_rejects_other_plans():
    p = plan()
    s = geloc.BatchSampler(p)
    state = s.state_dict(1)
    _, table, toml = synthetic_set()
    other = geloc.Plan.from_toml(toml, [table], GLOBAL_BATCH, seed=6)
    with pytest.raises(geloc.PlanError, match="does not match"):
        geloc.BatchSampler(other).load_state_dict(state)
    with pytest.raises(geloc.PlanError):
        geloc.BatchSampler(p).load_state_dict({**state, "step": 99})


def test_dust3r_string_equals_toml_and_pickles():
    _, table, _ = synthetic_set()
    d = geloc.Plan.from_dust3r(MIX_DUST3R, [table], GLOBAL_BATCH, seed=5)
    t = plan()
    assert d.canonical == t.canonical and d.hash == t.hash
    assert list(geloc.BatchSampler(d, epoch=2)) == list(geloc.BatchSampler(t, epoch=2))
    q = pickle.loads(pickle.dumps(t))
    assert q.hash == t.hash
    assert list(geloc.BatchSampler(q, epoch=2)) == list(geloc.BatchSampler(t, epoch=2))


def test_bad_specs_raise():
    _, table, toml = synthetic_set()
    with pytest.raises(geloc.PlanError):
        geloc.Plan.from_dust3r("24 @ __import__('os')", [table], 8)
    with pytest.raises(geloc.PlanError, match="no pair table"):
        geloc.Plan.from_dust3r("4 @ MegaDepth(split='train')", [table], 8)
    with pytest.raises(geloc.PlanError):
        geloc.Plan.from_toml(toml + ".missing", [table], 8)
    with pytest.raises(ValueError):
        geloc.Plan.from_toml(toml, [table], 0)
    with pytest.raises(ValueError, match="divide"):
        geloc.BatchSampler(plan(), rank=0, world=3)
    with pytest.raises(ValueError):
        geloc.BatchSampler(plan(), rank=2, world=2)
