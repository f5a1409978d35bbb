"""A suite's cell configs, derived from one compose (bench.app.CellConfigs), are the configs
that compose gives each cell: the same keys in the same order, the same values and
interpolations, struct mode, the same run identity; and errors read the same."""
import pytest
from hydra import compose, initialize_config_module
from hydra.errors import ConfigCompositionException, MissingConfigException
from omegaconf import OmegaConf

import bench.__main__  # noqa: F401 - registers the run_name resolver, as the command does
from bench.app import CellConfigs
from bench.kernel import suite_cells
from bench.records import identity
from bench.runner import params_of


@pytest.fixture(scope="module")
def hydra_app():
    with initialize_config_module(config_module="bench.conf", version_base="1.3"):
        yield


def suite(name):
    return compose(config_name="config", overrides=[f"suite={name}"]).suite


def assert_same(derived, composed):
    assert OmegaConf.to_container(derived) == OmegaConf.to_container(composed)
    assert OmegaConf.to_yaml(derived) == OmegaConf.to_yaml(composed)  # key order too
    assert OmegaConf.to_yaml(derived, resolve=True) == OmegaConf.to_yaml(composed, resolve=True)
    assert OmegaConf.is_struct(derived) and OmegaConf.is_struct(composed)
    ids = [identity(params_of(c.method), params_of(c.dataset), c.seed, {})["config_digest"]
           for c in (derived, composed)]
    assert ids[0] == ids[1]


def cells_of(name):
    """Every cell of suite `name`; of hopkins155 (840 cells: a compose costs 0.1 s each) every
    method on the first sequence of each block, with every body."""
    spec = suite(name)
    cells = [o + [f"trials={t}"] for o, t, _ in suite_cells(spec)]
    if name == "hopkins155":
        first = {f"dataset.sequence={b.sweep['dataset.sequence'][0]}" for b in spec.blocks}
        cells = [c for c in cells if first & set(c)]
    return cells


@pytest.mark.parametrize("name, base, count", [
    ("nightly", [], 58),
    ("nightly", ["seed=3", "+dataset.extra=1", "ml_bound=true"], 58),
    ("hopkins155", [], 6 * (2 + 3 + 5)),
])
def test_every_cell_config_is_the_composed_one(hydra_app, name, base, count):
    configs = CellConfigs(base)
    cells = cells_of(name)
    assert len(cells) == count
    for cell in cells:
        assert_same(configs(cell), compose(config_name="config", overrides=base + cell))


def test_overrides_apply_in_order_and_groups_fall_back_to_compose(hydra_app):
    configs = CellConfigs(["seed=2", "trials=7"])
    cfg = configs(["method=para", "dataset=approach", "dataset.noise=0.5", "trials=3"])
    assert (cfg.dataset.noise, cfg.trials, cfg.seed, cfg.method.f) == (0.5, 3, 2, None)
    cell = ["method=weak", "dataset=house", "dataset.frames=null", "missing=complete"]
    assert_same(configs(cell), compose(config_name="config",
                                       overrides=["seed=2", "trials=7"] + cell))
    # a group override among the values: the cell is composed (here: an unknown group)
    with pytest.raises(MissingConfigException):
        configs(["method=weak", "dataset=approach", "hydra/launcher=nosuch"])


@pytest.mark.parametrize("cell, error", [
    (["method=weak", "dataset=approach", "dataset.nosuch=1"], ConfigCompositionException),
    (["method=weak", "dataset=approach", "dataset.noise=1,2"], ConfigCompositionException),
    (["method=weak", "dataset=approach", "+dataset.noise=3"], ConfigCompositionException),
    (["method=weak", "dataset=approach", "~dataset.nosuch"], ConfigCompositionException),
    (["method=nosuch", "dataset=approach"], MissingConfigException),
])
def test_bad_overrides_fail_as_compose_fails(hydra_app, cell, error):
    with pytest.raises(error) as composed:
        compose(config_name="config", overrides=cell)
    with pytest.raises(error) as derived:
        CellConfigs([])(cell)
    assert str(derived.value) == str(composed.value)


def test_init_methods_get_the_method_config(hydra_app):
    expected = compose(config_name="config", overrides=["method=affine_iterative"]).method
    assert OmegaConf.to_container(CellConfigs([]).method("affine_iterative")) == \
        OmegaConf.to_container(expected)
