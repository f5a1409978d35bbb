"""A suite's cell configs, derived from one compose (bench.app.CellConfigs), are the configs
that compose gives each cell: the same keys in the same order, the same values and
interpolations, struct mode, the same run identity; and errors read the same."""
import pytest
from hydra import compose, initialize_config_module
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import ConfigCompositionException, MissingConfigException
from omegaconf import OmegaConf, open_dict

import bench.__main__  # noqa: F401 - registers the run_name resolver, as the command does
from bench.app import CellConfigs
from bench.kernel import suite_cells
from bench.records import identity
from bench.runner import params_of


@pytest.fixture(scope="module")
def hydra_app():
    with initialize_config_module(config_module="bench.conf", version_base="1.3"):
        yield


def suite(name, *overrides):
    return compose(config_name="config", overrides=[f"suite={name}", *overrides]).suite


def assert_same(derived, composed):
    assert OmegaConf.to_container(derived) == OmegaConf.to_container(composed)
    assert OmegaConf.to_yaml(derived) == OmegaConf.to_yaml(composed)  # key order too
    assert OmegaConf.to_yaml(derived, resolve=True) == OmegaConf.to_yaml(composed, resolve=True)
    assert OmegaConf.is_struct(derived) and OmegaConf.is_struct(composed)
    ids = [identity(params_of(c.method), params_of(c.dataset), c.seed, {})["config_digest"]
           for c in (derived, composed)]
    assert ids[0] == ids[1]


def cells_of(name, *overrides):
    """Every cell of suite `name` (with `overrides` of the suite); of hopkins155 (840 cells: a
    compose costs 0.1 s each) every method on the first sequence of each block, with every
    body."""
    spec = suite(name, *overrides)
    cells = [o + [f"trials={t}"] for o, t, _ in suite_cells(spec)]
    if name == "hopkins155":
        first = {f"dataset.sequence={b.sweep['dataset.sequence'][0]}" for b in spec.blocks}
        cells = [c for c in cells if first & set(c)]
    return cells


@pytest.mark.parametrize("name, grid, base, count", [
    ("nightly", [], [], 58),
    ("nightly", [], ["seed=3", "+dataset.extra=1", "ml_bound=true"], 58),
    ("hopkins155", [], [], 6 * (2 + 3 + 5)),
    # bench/conf/suite/map.yaml: 2 motions x 2 depth ratios x 2 missing shares, 6 methods
    ("map", ["suite.grid=small"], [], 2 * 2 * 2 * 6),
])
def test_every_cell_config_is_the_composed_one(hydra_app, name, grid, base, count):
    configs = CellConfigs(base)
    cells = cells_of(name, *grid)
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


@pytest.mark.parametrize("text", [
    "dataset.noise=0", "dataset.noise=-0", "dataset.noise=2", "dataset.noise=0.25",
    "dataset.noise=-1.5", "dataset.noise=10.000", "trials=40", "+dataset.extra=3",
    "~dataset.noise=1.0", "dataset@x.noise=2",
])
def test_a_new_number_reads_as_hydras_parser_reads_it(hydra_app, text):
    configs = CellConfigs([])
    head = text.partition("=")[0]
    configs._override(f"{head}=7")  # the parser's override of `head=`, a number
    configs._parser = None  # a new number of the same key is not parsed again
    made = configs._override(text)
    (parsed,) = OverridesParser.create().parse_overrides([text])
    assert made == parsed and type(made.value()) is type(parsed.value())


@pytest.mark.parametrize("value", ["1e-1", "1_0", "+2", ".5", "2.", "007", "0x10", "-inf",
                                   "1.5.2", "3 "])
def test_other_values_go_to_hydras_parser(hydra_app, value):
    # not numbers to the subset that is made without the parser: parsed, as compose does
    configs, cell = CellConfigs([]), ["method=weak", "dataset=grid", f"dataset.noise={value}"]
    configs(["method=weak", "dataset=grid", "dataset.noise=2"])
    assert_same(configs(cell), compose(config_name="config", overrides=cell))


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


def test_a_cell_run_again_in_a_later_look_gets_its_own_config(hydra_app):
    # bench.looks runs a map cell to 16 trials, then on to 32 with resume=true
    configs = CellConfigs([])
    cell = suite_cells(suite("map", "suite.grid=small"))[-1][0]  # colmap, method.mode=bound
    first = configs(cell + ["trials=16"])
    again = configs(cell + ["trials=32", "resume=true"])
    assert_same(again, compose(config_name="config",
                               overrides=cell + ["trials=32", "resume=true"]))
    assert_same(first, compose(config_name="config", overrides=cell + ["trials=16"]))
    assert (first.trials, first.resume, again.trials, again.resume) == (16, False, 32, True)


def test_a_cell_that_changes_its_config_changes_no_other_cells(hydra_app):
    configs = CellConfigs([])
    cell = ["method=para", "dataset=grid", "dataset.noise=2", "trials=3"]
    cfg = configs(cell)
    cfg.dataset.noise, cfg.method.f, cfg.trials = 9.0, 5.0, 99
    with open_dict(cfg):
        cfg.dataset.extra, cfg.extra = 1, {"a": 1}
        del cfg.missing
    assert (cfg.dataset.noise, cfg.method.f, cfg.trials, "missing" in cfg) == (9.0, 5.0, 99,
                                                                               False)
    for later in (cell, ["method=para", "dataset=grid", "trials=3"],
                  ["method=weak", "dataset=grid", "dataset.noise=2"]):
        assert_same(configs(later), compose(config_name="config", overrides=later))
