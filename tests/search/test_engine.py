"""The synthesis engine: global then local search of a box, seeded, budgets in evaluations."""
import numpy as np

from synth.search.engine import EngineSettings, SearchSpace, engine_search


def _rastrigin_with_constraint(X):
    # many local minima; the global one of the unconstrained part is at (0.3, -0.2); points with
    # x0 + x1 > 0.6 are infeasible (merit above 1e6 as the batch evaluator writes it)
    Z = X - np.array([0.3, -0.2])
    f = 20 + np.sum(Z ** 2 - 10 * np.cos(2 * np.pi * Z), axis=1)
    bad = X[:, 0] + X[:, 1] > 0.6
    return np.where(bad, 1e6 + (X[:, 0] + X[:, 1] - 0.6), f)


def test_finds_the_global_minimum_of_a_multimodal_function():
    sp = SearchSpace(("a", "b"), np.array([-5.0, -5.0]), np.array([5.0, 5.0]), _rastrigin_with_constraint)
    res = engine_search(sp, EngineSettings(seed=1, population=40, generations=60, local_evaluations=400))
    assert np.allclose(res.x, [0.3, -0.2], atol=1e-3)
    assert res.merit < 1e-5
    assert res.evaluations == res.global_evaluations + res.local_evaluations


def test_same_seed_same_answer_and_fixed_coordinates_stay_fixed():
    lo, hi = np.array([-5.0, -5.0, 2.0]), np.array([5.0, 5.0, 2.0])
    sp = SearchSpace(("a", "b", "c"), lo, hi, lambda X: _rastrigin_with_constraint(X[:, :2]) + X[:, 2])
    a = engine_search(sp, EngineSettings(seed=7, population=16, generations=10, local_evaluations=60))
    b = engine_search(sp, EngineSettings(seed=7, population=16, generations=10, local_evaluations=60))
    assert np.array_equal(a.x, b.x) and a.merit == b.merit and a.evaluations == b.evaluations
    assert a.x[2] == 2.0


def _counted_space(screen_fn):
    """A search space over the constrained Rastrigin with a screen; ``calls`` counts the points each merit saw."""
    calls = {"exact": 0, "screen": 0}

    def exact(X):
        calls["exact"] += len(X)
        return _rastrigin_with_constraint(X)

    def screen(X):
        calls["screen"] += len(X)
        return screen_fn(X)

    return SearchSpace(("a", "b"), np.array([-5.0, -5.0]), np.array([5.0, 5.0]), exact, screen=screen), calls


def test_screening_merit_guides_the_global_phase_only():
    sp, calls = _counted_space(lambda X: _rastrigin_with_constraint(X) * 0.5)  # a cheaper, biased estimate
    res = engine_search(sp, EngineSettings(seed=0, population=20, generations=20, local_evaluations=200))
    assert calls["screen"] == res.global_evaluations and calls["exact"] == res.local_evaluations
    assert res.merit == _rastrigin_with_constraint(res.x[None, :])[0]  # the reported merit is the exact one


def test_a_blind_screen_sends_the_global_phase_to_whole_runs():
    # a screen that cannot judge any candidate (every cut run infeasible alike, as for a plant slower than the cut)
    sp, calls = _counted_space(lambda X: np.full(len(X), 1e6 + 1.0))
    res = engine_search(sp, EngineSettings(seed=1, population=40, generations=60, local_evaluations=400))
    assert res.screen_repeated
    assert np.allclose(res.x, [0.3, -0.2], atol=1e-3) and res.merit < 1e-5  # found on whole runs
    assert res.evaluations == calls["exact"] + calls["screen"]
    assert res.global_evaluations + res.local_evaluations == res.evaluations


def test_a_screen_that_finds_feasible_candidates_is_not_repeated():
    sp = SearchSpace(("a", "b"), np.array([-5.0, -5.0]), np.array([5.0, 5.0]), _rastrigin_with_constraint,
                     screen=lambda X: _rastrigin_with_constraint(X) * 0.5)
    assert not engine_search(sp, EngineSettings(seed=0, population=20, generations=20,
                                                local_evaluations=100)).screen_repeated


def test_warm_points_replace_the_global_phase_when_they_lead_to_a_feasible_design():
    sp, calls = _counted_space(lambda X: _rastrigin_with_constraint(X) * 0.5)
    res = engine_search(sp, EngineSettings(seed=0, population=20, generations=20, local_evaluations=200),
                        warm=np.array([[0.5, -0.1], [0.2, -0.4]]))
    assert res.warm == "used" and calls["screen"] == 0 and res.generations == 0
    assert np.allclose(res.x, [0.3, -0.2], atol=1e-3) and res.merit < 1e-5
    assert calls["exact"] == res.evaluations == res.warm_evaluations == res.local_evaluations


def test_warm_points_that_lead_nowhere_fall_back_to_the_global_phase():
    # x0 > 3 is a flat infeasible plateau: a compass search from there never improves
    def merit(X):
        return np.where(X[:, 0] > 3.0, 1e6 + 1.0, _rastrigin_with_constraint(X))
    sp = SearchSpace(("a", "b"), np.array([-5.0, -5.0]), np.array([5.0, 5.0]), merit)
    settings = EngineSettings(seed=1, population=40, generations=60, local_evaluations=400)
    res = engine_search(sp, settings, warm=np.array([[4.5, 4.5]]))
    cold = engine_search(sp, settings)
    assert res.warm == "fell back" and res.generations == cold.generations > 0
    assert np.allclose(res.x, [0.3, -0.2], atol=1e-3) and res.merit < 1e-5
    assert res.evaluations == res.global_evaluations + res.local_evaluations > res.warm_evaluations > 0


def test_bounded_merits_leave_the_compass_steps_as_on_exact_merits():
    """``evaluate_below``: a candidate whose merit is only known to be no better than the compass's point (a lower
    bound at or above it) cannot be the move, so the search is the one on exact merits, point for point."""
    seen = {"bounded": 0}

    def below_fn(X, below):
        m = _rastrigin_with_constraint(X)
        known = m < below  # the others: the weakest bound, ``below`` itself (they then rank with the best)
        seen["bounded"] += int(np.sum(~known))
        return np.where(known, m, below), known

    settings = EngineSettings(seed=3, population=16, generations=8, local_evaluations=300)
    lo, hi = np.array([-5.0, -5.0]), np.array([5.0, 5.0])
    plain = engine_search(SearchSpace(("a", "b"), lo, hi, _rastrigin_with_constraint), settings)
    bounded = engine_search(SearchSpace(("a", "b"), lo, hi, _rastrigin_with_constraint, evaluate_below=below_fn),
                            settings)
    assert np.array_equal(bounded.x, plain.x) and bounded.merit == plain.merit
    assert bounded.evaluations == plain.evaluations and bounded.local_evaluations == plain.local_evaluations
    assert bounded.bounded_evaluations == seen["bounded"] > 0 and plain.bounded_evaluations == 0
    # the design's runners-up (a design-pool round's warm start, a family's alternatives) are those of exact merits:
    # a bounded point picked on its bound is scored exactly and the pick repeated
    assert [m for m, _ in bounded.archive_best] == [m for m, _ in plain.archive_best]
    assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(bounded.archive_best, plain.archive_best))
    assert 0 < bounded.rescored_evaluations < bounded.bounded_evaluations
    assert bounded.feasible_evaluations <= plain.feasible_evaluations  # a bounded point is known feasible once rescored
