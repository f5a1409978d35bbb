"""docs/map.md's claims (reports/map/findings.py) on small hand-made maps: who wins where
decides what the page says, and a map whose winners change changes its claims."""
from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest

from reports.map.findings import page, run_grid, versus
from reports.map.grid import FLOOR, RELATIVE, map_table

METHODS = ("orthographic", "weak", "para", "symmetric", "affine_iterative")
#: Four grid points: two motions by two perspective strengths.
POINTS = [dict(motion=m, depth_ratio=d, offset=0.1, noise=1.0, missing=0.0)
          for m, d in itertools.product(("approach", "lateral"), (1.5, 80.0))]
#: Six paired trials; the same wobble for every method, so that differences are exact.
WOBBLE = np.array([0.0, 0.01, -0.01, 0.005, -0.005, 0.002])


def results(errors) -> pd.DataFrame:
    """A map run's results: errors(point, method) is the mean error of `method` at the grid
    point (inf: every trial failed); COLMAP's bound at 0.05 everywhere."""
    rows = []
    for point in POINTS:
        params = pd.Series(point).to_json()
        label = f"grid[{point['motion']},{point['depth_ratio']:g}]"
        for method in (*METHODS, "colmap[mode=bound]"):
            mean = 0.05 if method.startswith("colmap") else errors(point, method)
            for k, w in enumerate(WOBBLE):
                failed = np.isinf(mean)
                rows.append({"method": method, "dataset": label, "trial": k, "seed": k,
                             "status": "failed" if failed else "ok",
                             "shape_rms_mirror": np.nan if failed else mean + w,
                             "shape_rms": np.nan if failed else mean + w, "seconds": 0.5,
                             "prepare_seconds": 0.25,
                             "method_params": '{"mode": "bound"}'
                             if method.startswith("colmap") else "{}",
                             "dataset_params": params})
    return pd.DataFrame(rows)


def doc(errors) -> str:
    df = results(errors)
    return page(df, map_table(df), RELATIVE, FLOOR, "small")


def paragraph(text: str, start: str) -> str:
    """The paragraph of `text` that starts with `start` (its lines joined)."""
    (found,) = [p for p in text.split("\n\n") if p.startswith(start)]
    return " ".join(found.split())


def weak_everywhere(point, method):
    """weak 0.1 at every point; the others five times that, orthographic worst."""
    return {"weak": 0.1, "orthographic": 0.8}.get(method, 0.5)


def weak_far_para_near(point, method):
    """Strong perspective (depth_ratio 1.5): para and affine_iterative best (0.1), weak
    worse (0.5); far (80): weak best (0.1), the others 0.5; symmetric fails near."""
    near = point["depth_ratio"] == 1.5
    if method == "symmetric" and near:
        return np.inf
    if near:
        return 0.1 if method in ("para", "affine_iterative") else 0.5
    return 0.1 if method == "weak" else 0.5


WEAK_CLAIM = "**\"In practical applications, the weak perspective model"
ORTH_CLAIM = "**\"The orthographic model is omitted"
ITERATIVE_CLAIM = "**The iterative paraperspective algorithm is more accurate"
SYMMETRIC_CLAIM = "**\"Our model achieves the accuracy comparable"


def test_the_winner_everywhere_is_the_pages_winner_and_its_claims_hold():
    text = doc(weak_everywhere)
    assert "- **weak** is best at 4 of 4 grid points (approach 2, lateral 2)" in text
    assert "- **orthographic** is best at no grid point (equivalent to the best at 0)." in text
    assert paragraph(text, WEAK_CLAIM).endswith(
        "Holds at 4 of 4 grid points (100%). By depth_ratio: it holds (at 80% of the points "
        "or more) at 1.5, 80; it does not (at 20% or less) at none. By noise: it holds (at "
        "80% of the points or more) at 1; it does not (at 20% or less) at none.")
    assert "Holds at 4 of 4 grid points (100%)." in paragraph(text, ORTH_CLAIM)
    # para and affine_iterative both 0.5 + the same wobble: equal, so never "better"
    assert "Holds at 0 of 4 grid points (0%)." in paragraph(text, ITERATIVE_CLAIM)
    # symmetric and para equal: equivalent, the claim holds
    assert "Holds at 4 of 4 grid points (100%)." in paragraph(text, SYMMETRIC_CLAIM)
    assert "0 of 4 grid points" in paragraph(text, "Where the centroid's image sits still")
    # 4 points x 6 methods (the bound among them) x 6 trials x 0.5 s, and x 0.25 s
    assert ("the methods' own time (`seconds`) summed to 72 s and the harness's per-trial "
            "preparation (`prepare_seconds`) to 36 s.") in " ".join(text.split())


def test_winners_that_change_with_the_perspective_change_the_claims():
    text = doc(weak_far_para_near)
    assert "- **weak** is best at 2 of 4 grid points (approach 1, lateral 1); most often " \
           "at depth_ratio 80 at 2" in text
    assert "- **para** is best at 2 of 4 grid points" in text
    assert paragraph(text, WEAK_CLAIM).endswith(
        "Holds at 2 of 4 grid points (50%). By depth_ratio: it holds (at 80% of the points "
        "or more) at 80; it does not (at 20% or less) at 1.5. By noise: it holds (at 80% of "
        "the points or more) at none; it does not (at 20% or less) at none.")
    # affine_iterative beats para only where both are not at their best together: far,
    # where both are 0.5, they are equal; near both are 0.1: never better
    assert "Holds at 0 of 4 grid points (0%)." in paragraph(text, ITERATIVE_CLAIM)
    # symmetric failed near (2 points), equals para far (2 points)
    assert "Holds at 2 of 4 grid points (50%)." in paragraph(text, SYMMETRIC_CLAIM)
    assert "2 of 4 grid points" in paragraph(text, "Where the centroid's image sits still")
    hopeless = doc(lambda point, method: 0.5 if method == "weak" else 0.9)
    assert "At 4 grid points even the best method's mean error is above 0.3" in hopeless


def test_versus_pairs_two_methods_at_every_grid_point():
    df = results(weak_far_para_near)
    verdicts = versus(df, "symmetric", "para", RELATIVE, FLOOR).set_index("depth_ratio")
    assert verdicts.loc[1.5, "verdict"].tolist() == ["failed"] * 2
    assert verdicts.loc[80.0, "verdict"].tolist() == ["equivalent"] * 2
    better = versus(df, "para", "weak", RELATIVE, FLOOR).set_index("depth_ratio")
    assert better.loc[1.5, "verdict"].tolist() == ["better"] * 2  # 0.1 against 0.5
    assert better.loc[80.0, "verdict"].tolist() == ["worse"] * 2
    assert versus(df, "para", "symmetric", RELATIVE, FLOOR).set_index("depth_ratio").loc[
        1.5, "verdict"].tolist() == ["b failed"] * 2


@pytest.mark.parametrize("config, grid", [
    ("suite:\n  grid: small\n", "small"), ("suite: {}\n", "default"), (None, "default")])
def test_the_page_names_the_grid_of_its_run(tmp_path, config, grid):
    if config is not None:
        (tmp_path / "0").mkdir()
        (tmp_path / "0" / "config.yaml").write_text(config)
    assert run_grid(tmp_path) == grid
