"""The synthetic generators: exact truth, visibility, determinism, the designed motions."""
from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest
from omegaconf import OmegaConf
from scipy.spatial.transform import Rotation

from bench.types import ConfigError, Sequence
from datasets.projection import MODELS, camera_points, depths, project
from datasets.scenes import euler_rotation
from datasets.synthetic import Approach, Axial, Christy, Deep, Lateral, Orbit

GENERATORS = {"approach": Approach, "lateral": Lateral, "orbit": Orbit, "axial": Axial,
              "deep": Deep, "christy": Christy}
CONF = os.path.join(os.path.dirname(__file__), os.pardir, "bench", "conf")


def rng(seed=0):
    return np.random.default_rng(seed)


def angle_deg(R):
    return np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("name", GENERATORS)
def test_truth_reprojects_exactly(name, model):
    seq = GENERATORS[name](noise=0.0).sequence(rng(1), model=model)
    tr = seq.truth
    assert isinstance(seq, Sequence) and seq.name == name and seq.complete()
    assert np.abs(project(tr.points, tr.R, tr.t, seq.K, model) - seq.tracks).max() < 1e-10
    assert np.allclose(tr.R @ np.swapaxes(tr.R, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(tr.R), 1.0)
    assert np.allclose(tr.points.mean(axis=0), 0.0, atol=1e-12)
    assert seq.meta["generator"] == name and seq.meta["model"] == model


@pytest.mark.parametrize("name", GENERATORS)
def test_points_in_front_and_inside_the_image(name):
    gen = GENERATORS[name]()
    w, h = gen.image_size
    for seed in range(20):
        seq = gen.sequence(rng(seed))
        tr = seq.truth
        assert (depths(tr.points, tr.R, tr.t) > 0).all()
        exact = project(tr.points, tr.R, tr.t, seq.K)
        assert (exact >= 0).all() and (exact[..., 0] <= w).all() and (exact[..., 1] <= h).all()
        assert seq.K[0, 2] == w / 2 and seq.K[1, 2] == h / 2


@pytest.mark.parametrize("name", GENERATORS)
def test_noise_has_the_asked_std(name):
    gen = GENERATORS[name]
    clean = gen(noise=0.0, scene_seed=4).sequence(rng(2))
    noisy = gen(noise=2.0, scene_seed=4).sequence(rng(2))
    d = noisy.tracks - clean.tracks
    assert abs(d.std() - 2.0) < 0.25 and abs(d.mean()) < 0.25


@pytest.mark.parametrize("name", GENERATORS)
def test_deterministic_for_a_seeded_rng(name):
    gen = GENERATORS[name]()
    a, b, c = gen.sequence(rng(5)), gen.sequence(rng(5)), gen.sequence(rng(6))
    assert np.array_equal(a.tracks, b.tracks) and np.array_equal(a.truth.points, b.truth.points)
    assert not np.allclose(a.truth.points, c.truth.points)  # scene_seed null: new object


def test_scene_seed_fixes_the_object_not_the_noise():
    gen = Approach(scene_seed=7)
    a, b = gen.sequence(rng(0)), gen.sequence(rng(1))
    assert np.array_equal(a.truth.points, b.truth.points)
    assert not np.allclose(a.tracks, b.tracks)
    assert not np.allclose(Approach(scene_seed=8).sequence(rng(0)).truth.points, a.truth.points)


@pytest.mark.parametrize("model", ["orthographic", "weak", "para"])
@pytest.mark.parametrize("name", GENERATORS)
def test_affine_images_differ_from_perspective(name, model):
    gen = GENERATORS[name](noise=0.0, scene_seed=3)
    persp = gen.sequence(rng(0)).tracks
    affine = gen.sequence(rng(0), model=model).tracks
    assert np.abs(affine - persp).max() > 0.5


def test_orthographic_scene_is_in_pixel_units():
    gen = Approach(noise=0.0, scene_seed=3)
    persp, ortho = gen.sequence(rng(0)), gen.sequence(rng(0), model="orthographic")
    s = ortho.meta["scale"]
    assert s == pytest.approx(600.0 / persp.truth.t[:, 2].mean())
    assert np.allclose(ortho.truth.points, s * persp.truth.points)
    assert np.array_equal(ortho.truth.R, persp.truth.R)


@pytest.mark.parametrize("D", [3.0, 5.0, 8.0])
@pytest.mark.parametrize("motion", ["parallel", "toward"])
def test_christy_relative_distance(motion, D):
    seq = Christy(D=D, motion=motion).sequence(rng(3))
    tr = seq.truth
    diff = tr.points[:, None] - tr.points[None]
    diameter = np.linalg.norm(diff, axis=-1).max()
    rel = np.linalg.norm(tr.t, axis=1) / diameter  # the centroid is the world origin
    assert seq.frames == 15 and seq.points == 42
    assert np.allclose(seq.K, [[1000, 0, 256], [0, 1000, 256], [0, 0, 1]])
    assert rel[7] == pytest.approx(D, rel=1e-12)
    steps = [angle_deg(tr.R[m + 1] @ tr.R[m].T) for m in range(14)]
    assert np.allclose(steps, 2.0)
    if motion == "toward":
        assert rel.mean() == pytest.approx(D, rel=1e-12)
        assert np.all(np.diff(rel) < 0) and rel[0] - rel[-1] == pytest.approx(0.5)
        assert np.allclose(tr.t[:, :2], tr.t[0, :2])  # fixed offset from the optical axis
        assert np.linalg.norm(tr.t[0, :2]) > 0
    else:
        assert np.allclose(tr.t[:, 1:], tr.t[0, 1:])  # parallel to the image plane
        assert np.ptp(tr.t[:, 0]) == pytest.approx(0.2 * diameter)


def test_approach_motion():
    seq = Approach(noise=0.0).sequence(rng(0))
    tr, pp = seq.truth, seq.K[:2, 2]
    dist = np.linalg.norm(tr.t, axis=1)
    assert 1.6 < dist[0] / dist[-1] < 2.5 and np.all(np.diff(dist) < 0)
    # The path does not pass near the camera centre.
    d = tr.t[-1] - tr.t[0]
    closest = tr.t[0] - d * np.clip(-(tr.t[0] @ d) / (d @ d), 0, 1)
    assert np.linalg.norm(closest) > 4.0
    # The centroid's image drifts and its direction from the principal point turns.
    c = project(np.zeros((1, 3)), tr.R, tr.t, seq.K)[:, 0] - pp
    cos = c[0] @ c[-1] / np.linalg.norm(c[0]) / np.linalg.norm(c[-1])
    assert np.degrees(np.arccos(cos)) > 60 and np.linalg.norm(c[-1] - c[0]) > 80
    # A few tens of degrees in all, about more than one axis.
    rel = tr.R[1:] @ tr.R[0].T
    assert 20 < angle_deg(rel[-1]) < 90
    axes = np.array([[r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]] for r in rel])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    assert np.degrees(np.arccos(np.clip(axes[0] @ axes[-1], -1, 1))) > 3


def test_axial_centroid_stays_on_the_optical_axis():
    seq = Axial(noise=0.0).sequence(rng(0))
    tr = seq.truth
    assert np.array_equal(tr.t[:, :2], np.zeros((seq.frames, 2)))
    centroid_image = seq.tracks.mean(axis=1)
    assert np.abs(centroid_image - seq.K[:2, 2]).max() < 5.0
    assert tr.t[0, 2] / tr.t[-1, 2] > 1.6


def test_lateral_and_orbit_motions():
    tr = Lateral().sequence(rng(0)).truth
    assert np.allclose(tr.t[:, 2], tr.t[0, 2]) and np.ptp(tr.t[:, 0]) > 1.0
    tr = Orbit().sequence(rng(0)).truth
    centres = -np.einsum("mji,mj->mi", tr.R, tr.t)  # camera centres in the world
    assert np.allclose(np.linalg.norm(centres, axis=1), np.linalg.norm(tr.t[0]))
    assert np.allclose(centres[:, 1], centres[0, 1])  # a circle about the world y axis
    assert angle_deg(tr.R[-1] @ tr.R[0].T) == pytest.approx(60.0)


def test_euler_rotation_is_scipys_extrinsic_xyz():
    # datasets.scenes multiplies the elementary rotations out itself (scipy's call took a
    # fifth of a draw); it must keep scipy's convention, to rounding.
    angles = rng(3).uniform(-720.0, 720.0, size=(5000, 3))
    R = euler_rotation(angles)
    assert np.abs(R - Rotation.from_euler("xyz", angles, degrees=True).as_matrix()).max() < 1e-15
    assert np.array_equal(euler_rotation(angles[:20].reshape(4, 5, 3)), R[:20].reshape(4, 5, 3, 3))
    assert np.array_equal(euler_rotation(list(angles[7])), R[7])
    assert np.array_equal(euler_rotation([[0, 0, 0]]), np.eye(3)[None])


def test_depths_are_the_camera_z():
    tr = Orbit().sequence(rng(0)).truth
    z = camera_points(tr.points, tr.R, tr.t)[..., 2]
    assert np.abs(depths(tr.points, tr.R, tr.t) - z).max() <= 1e-15 * np.abs(z).max()


def test_deep_has_strong_perspective():
    seq = Deep(noise=0.0).sequence(rng(0))
    z = depths(seq.truth.points, seq.truth.R, seq.truth.t)
    assert (z.max(axis=1) / z.min(axis=1)).max() > 1.7
    assert z.mean(axis=1)[0] / z.mean(axis=1)[-1] > 1.8


BAD = [
    (Approach, {"end_distance": 2.0}, "end_distance"),
    (Approach, {"start_offset": [-9.0, 0.0]}, "start_offset"),
    (Approach, {"end_distance": -1.0}, "end_distance"),
    (Approach, {"frames": 2}, "frames"),
    (Approach, {"points": 3}, "points"),
    (Approach, {"points": 12.5}, "points"),
    (Approach, {"noise": -1.0}, "noise"),
    (Approach, {"f": 0.0}, "f"),
    (Approach, {"f": 5000.0}, "f"),
    (Approach, {"image_size": [600]}, "image_size"),
    (Approach, {"image_size": [600, "wide"]}, "image_size"),
    (Approach, {"rotation": [1.0, 2.0]}, "rotation"),
    (Approach, {"radius": 0.0}, "radius"),
    (Approach, {"scene_seed": -1}, "scene_seed"),
    (Approach, {"noise": "loud"}, "noise"),
    (Deep, {"end_distance": 1.2}, "end_distance"),
    (Lateral, {"distance": 3.0}, "distance"),
    (Axial, {"end_distance": 0.5}, "end_distance"),
    (Orbit, {"distance": 0.8}, "distance"),
    (Orbit, {"offset": [5.0, 0.0]}, "offset"),
    (Christy, {"D": 2.0}, "`D`"),
    (Christy, {"D": 0.0}, "`D`"),
    (Christy, {"motion": "sideways"}, "motion"),
    (Christy, {"motion": "toward", "depth_travel": 9.0}, "depth_travel"),
    (Christy, {"offset": [1.0, 0.0]}, "offset"),
    (Christy, {"axis": [0.0, 0.0, 0.0]}, "axis"),
]


@pytest.mark.parametrize("cls,params,needle", BAD,
                         ids=[f"{c.label}-{'-'.join(p)}" for c, p, _ in BAD])
def test_bad_parameters_raise_config_error_naming_them(cls, params, needle):
    with pytest.raises(ConfigError) as err:
        cls(**params).sequence(rng(0))
    msg = str(err.value)
    assert needle in msg and "\n" not in msg and msg.startswith(cls.label + ":")


def test_unknown_model_is_a_config_error():
    with pytest.raises(ConfigError, match="perspective"):
        Approach().sequence(rng(0), model="fisheye")


def test_leaving_the_image_names_frame_and_point():
    with pytest.raises(ConfigError, match=r"approach: point \d+ leaves the 600x600 image in "
                                          r"frame \d+ .*`end_distance`"):
        Approach(end_distance=2.5).sequence(rng(0))


# --------------------------------------------------------------------------- configs
def compose_dataset(name: str, overrides=()):
    from hydra import compose, initialize_config_module
    with initialize_config_module(config_module="bench.conf", version_base="1.3"):
        if os.path.exists(os.path.join(CONF, "config.yaml")):
            # The default method's YAML may not exist yet; any method will do.
            method = [] if os.path.exists(os.path.join(CONF, "method", "symmetric.yaml")) \
                else ["method=weak"]
            cfg = compose(config_name="config",
                          overrides=[*method, f"dataset={name}", *overrides])
            return cfg.dataset
    cfg = OmegaConf.load(os.path.join(CONF, "dataset", f"{name}.yaml"))
    return OmegaConf.merge(cfg, OmegaConf.from_dotlist([o.split(".", 1)[1] for o in overrides]))


@pytest.mark.parametrize("name", GENERATORS)
def test_dataset_yaml_composes_instantiates_and_draws(name):
    from hydra.utils import instantiate
    cfg = compose_dataset(name)
    gen = instantiate(cfg)
    assert type(gen) is GENERATORS[name] and gen.stochastic
    # The YAML states every parameter, with the documented (dataclass) defaults.
    fields = {f.name: f.default for f in dataclasses.fields(gen)}
    yaml = OmegaConf.to_container(cfg)
    yaml.pop("_target_")
    assert set(yaml) == set(fields)
    for key, value in yaml.items():
        default = list(fields[key]) if isinstance(fields[key], tuple) else fields[key]
        assert value == default, key
    seq = gen.sequence(rng(0))
    assert seq.tracks.shape == (gen.frames, gen.points, 2)


def test_christy_yaml_override():
    from hydra.utils import instantiate
    gen = instantiate(compose_dataset("christy", ["dataset.D=3", "dataset.motion=toward"]))
    assert gen.D == 3 and gen.motion == "toward"
    assert gen.sequence(rng(0)).meta["params"]["D"] == 3


def test_file_yaml(tmp_path):
    from hydra.utils import instantiate
    from datasets.seqfile import FileDataset, save_sequence
    seq = Approach().sequence(rng(0))
    save_sequence(seq, tmp_path / "s.npz")
    ds = instantiate(compose_dataset("file", [f"dataset.path={tmp_path / 's.npz'}"]))
    assert isinstance(ds, FileDataset) and not ds.stochastic
    assert np.array_equal(ds.sequence(rng(0)).tracks, seq.tracks)
