"""engine.control.actions: the way from a frame to the nearest run of a label."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine.control import actions
from engine.graph import database
from engine.synthesis import bridges, walk
from tests.conftest import SAMPLE_ARCHIVE


@pytest.fixture(scope="module")
def db():
    files = [p for c in ("walk", "run", "jump") for p in sorted((SAMPLE_ARCHIVE / c).glob("*.bvh"))]
    return bridges.connect(database.create_database([(f"{p.parent.name}/{p.name}", engine.load_bvh(p)) for p in files]))


def test_a_plan_is_a_walk_of_the_graph_that_ends_on_a_run_of_the_label(db):
    g = db.graph
    fps = db.settings.fps
    rng = np.random.default_rng(0)
    starts = rng.choice(np.flatnonzero(db.label_mask("walk") & g.alive), 25)
    need = int(round(actions.MIN_RUN * fps))
    for label in ("run", "jump"):
        mask = db.label_mask(label)
        for f in starts.tolist():
            p = actions.plan(db, f, label)
            prev = f
            for x in p.path.tolist():
                assert x in g.targets[g.indptr[prev] : g.indptr[prev + 1]]
                prev = x
            end = int(p.path[-1])
            assert mask[end : end + need].all()
            assert p.seconds == pytest.approx(len(p.path) / fps) and p.seconds <= actions.HORIZON
            # a Walker told to follow it shows exactly that path, then holds the label
            w = walk.Walker(db, seed=3, start=f)
            w.follow(p.path, hold=mask)
            shown = [w.step().frame for _ in range(len(p.path) + need)]
            assert shown[: len(p.path)] == p.path.tolist() and mask[shown[len(p.path) - 1 :]].all()


def test_an_action_that_cannot_be_reached_says_why(db):
    f = int(np.flatnonzero(db.label_mask("walk") & db.graph.alive)[0])
    with pytest.raises(actions.Unreachable, match="no 'swim' in this database; its labels: jump, run, walk"):
        actions.plan(db, f, "swim")
    with pytest.raises(
        actions.Unreachable, match=r"run is \d+\.\d s away from here through the graph, beyond the 0.05 s"
    ):
        far = [x for x in range(db.num_frames) if db.graph.alive[x] and actions._index(db).field("run")[x] > 0.3]
        actions.plan(db, far[0], "run", horizon=0.05)
    assert actions.plan(db, int(np.flatnonzero(actions._index(db).goal("run"))[0]), "run").path.size == 0


def distinct_groups(db, seconds: float, distinct: bool) -> list[int]:
    """Every 0.5 s of a walk: how many different (labels, root direction) groups the 4 choices shown cover."""
    starts = np.flatnonzero(db.label_mask("walk") & db.graph.alive)
    w = walk.Walker(db, seed=5, start=int(starts[len(starts) // 3]))
    out = []
    for _ in range(int(seconds * 2)):
        cs = w.choices(4, distinct=distinct)
        groups = set()
        for c in cs:
            path = np.concatenate(([c.source], c.path))
            ground = np.concatenate(([w.position], c.root_path[:, [0, 2]]))
            groups.add(walk.choice_group(db, path, ground, w.facing))
        out.append(len(groups))
        for _ in range(15):
            w.step()
    return out


def test_distinct_choices_offer_the_best_of_each_group_first(db):
    today = distinct_groups(db, 20, False)
    distinct = distinct_groups(db, 20, True)
    assert np.mean(distinct) > np.mean(today)
    assert all(d >= t for d, t in zip(distinct, today, strict=True))
    assert walk.DIRECTIONS == ("ahead", "left", "back", "right")
