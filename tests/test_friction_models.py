"""Friction models and the friction TOML: odd symmetry, static level, round trip, bad files."""

import numpy as np
import pytest

from arcollide.errors import FrictionError
from arcollide.friction import (
    MODELS,
    FrictionSet,
    JointFriction,
    evaluate,
    load_friction,
    write_friction,
)

PARAMS = {
    "paper": {"a": 2.0, "b": 1.5, "c": 20.0, "d": 3.0},
    "coulomb_viscous": {"Fc": 2.0, "sigma2": 3.0},
    "stribeck": {"Fc": 2.0, "Fs": 3.5, "vs": 0.05, "delta": 1.5, "sigma2": 3.0},
    "sigmoid": {"Fc": 2.0, "vt": 0.01, "sigma2": 3.0},
}


@pytest.mark.parametrize("name", list(MODELS))
def test_model_is_odd_and_zero_at_rest(name):
    v = np.linspace(-2.0, 2.0, 401)
    tau = evaluate(name, PARAMS[name], v)
    np.testing.assert_allclose(tau, -evaluate(name, PARAMS[name], -v), atol=1e-12)
    assert evaluate(name, PARAMS[name], np.array([0.0]))[0] == 0.0
    assert np.all(tau[v > 0] > 0)


def _closed_form(name, p, v):
    """Each model's formula written out here, independently of arcollide.friction.models."""
    s, w = np.sign(v), np.abs(v)
    if name == "paper":
        return s * (p["a"] + p["b"] * np.exp(-p["c"] * w)) + p["d"] * v
    if name == "coulomb_viscous":
        return p["Fc"] * s + p["sigma2"] * v
    if name == "stribeck":
        return s * (p["Fc"] + (p["Fs"] - p["Fc"]) * np.exp(-((w / p["vs"]) ** p["delta"]))) + p["sigma2"] * v
    if name == "sigmoid":
        return p["Fc"] * np.tanh(v / p["vt"]) + p["sigma2"] * v
    raise AssertionError(name)


@pytest.mark.parametrize("name", list(MODELS))
def test_model_and_its_linear_basis_equal_the_closed_form(name):
    model = MODELS[name]
    v = np.concatenate([np.linspace(-1.5, 1.5, 51), [-1e-6, 1e-6, 0.05, -0.01]])
    want = _closed_form(name, PARAMS[name], v)
    np.testing.assert_allclose(evaluate(name, PARAMS[name], v), want, rtol=1e-12, atol=1e-12)
    theta = np.array([PARAMS[name][k] for k in model.linear])
    np.testing.assert_allclose(model.basis(PARAMS[name], v) @ theta, want, rtol=1e-12, atol=1e-12)
    assert set(model.linear) | set(model.nonlinear) == set(model.params)


@pytest.mark.parametrize("name", list(MODELS))
def test_sliding_level_is_the_closed_form_without_viscous(name):
    speed = np.array([0.0, 0.01, 0.05, 0.3, 1.5])
    p = PARAMS[name]
    viscous = p["d"] if name == "paper" else p["sigma2"]
    at_rest = {"paper": lambda: p["a"] + p["b"], "coulomb_viscous": lambda: p["Fc"],
               "stribeck": lambda: p["Fs"], "sigmoid": lambda: p["Fc"]}[name]()  # the limit 0+
    want = np.where(speed > 0, _closed_form(name, p, speed) - viscous * speed, at_rest)
    if name == "sigmoid":
        want = np.full(speed.shape, p["Fc"])  # the presliding state stands in for its tanh
    np.testing.assert_allclose(MODELS[name].sliding_level(p, speed), want, rtol=1e-12)


def test_static_level_is_breakaway():
    small = np.array([1e-9])
    for name in ("paper", "coulomb_viscous", "stribeck"):
        level = MODELS[name].static_level(PARAMS[name])
        assert evaluate(name, PARAMS[name], small)[0] == pytest.approx(level, rel=1e-6)
    assert MODELS["sigmoid"].static_level(PARAMS["sigmoid"]) == 2.0


def test_known_values():
    # Stribeck at v = vs: Fc + (Fs - Fc) e^-1 + sigma2 vs.
    p = PARAMS["stribeck"]
    want = 2.0 + 1.5 * np.exp(-1.0) + 3.0 * 0.05
    assert evaluate("stribeck", p, np.array([0.05]))[0] == pytest.approx(want)
    assert evaluate("paper", PARAMS["paper"], np.array([-0.1]))[0] == pytest.approx(
        -(2.0 + 1.5 * np.exp(-2.0)) - 0.3
    )


def test_unknown_model_and_missing_param():
    with pytest.raises(FrictionError, match="unknown friction model"):
        evaluate("lugre", {}, np.zeros(3))
    with pytest.raises(FrictionError, match=r"missing \['d'\]"):
        evaluate("paper", {"a": 1, "b": 1, "c": 1}, np.zeros(3))


def _set():
    joints = {
        "joint_2": JointFriction("joint_2", "stribeck", PARAMS["stribeck"], rms=0.05, r2=0.99,
                                 n_plateaus=20, v_min=0.01, v_max=1.5, n_levels=10,
                                 uncertainty={"Fc": 0.01}, criterion="bic",
                                 candidates={"paper": {"params": PARAMS["paper"], "rms": 0.1}}),
        "joint_5": JointFriction("joint_5", "coulomb_viscous", PARAMS["coulomb_viscous"]),
    }
    return FrictionSet(joints, {"toolkit_version": "0.1.0",
                                "inputs": [{"path": "a.mcap", "sha256": "00"}]})


def test_round_trip_and_torque_by_name(tmp_path):
    path = write_friction(tmp_path / "f.toml", _set())
    fs = load_friction(path)
    assert fs.joint_names == ("joint_2", "joint_5")
    jf = fs.joints["joint_2"]
    assert jf.model == "stribeck" and jf.params == PARAMS["stribeck"]
    assert (jf.rms, jf.r2, jf.n_plateaus, jf.n_levels, jf.criterion) == (0.05, 0.99, 20, 10, "bic")
    assert jf.uncertainty == {"Fc": 0.01}
    assert fs.provenance["inputs"][0]["sha256"] == "00"
    v = np.array([[0.3, -0.2], [-1.0, 0.5]])
    tau = fs.torque(["joint_5", "joint_2"], v)
    np.testing.assert_allclose(tau[:, 0], evaluate("coulomb_viscous", PARAMS["coulomb_viscous"], v[:, 0]))
    np.testing.assert_allclose(tau[:, 1], evaluate("stribeck", PARAMS["stribeck"], v[:, 1]))
    np.testing.assert_allclose(fs.static_levels(["joint_2", "joint_5"]), [3.5, 2.0])


def test_missing_joint_names_file_and_joints(tmp_path):
    fs = load_friction(write_friction(tmp_path / "f.toml", _set()))
    with pytest.raises(FrictionError, match=r"f\.toml.*joint_1") as err:
        fs.torque(["joint_1", "joint_2"], np.zeros((2, 2)))
    assert "joint_2" in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(
    "text, match",
    [
        (None, "not found"),
        ("this is [not toml", "not a valid TOML"),
        ('format_version = 2\n[joints.j1]\nmodel = "coulomb_viscous"\n[joints.j1.params]\nFc = 1.0\nsigma2 = 1.0\n',
         "format_version 2 is newer than this arcollide reads"),
        ('format = "arcollide-detector"\n', "format is 'arcollide-detector', expected 'arcollide-friction'"),
        ("[provenance]\nx = 1\n", "no \\[joints"),
        ('[joints.j1]\nmodel = "lugre"\n[joints.j1.params]\nFc = 1.0\n', "unknown friction model"),
        ('[joints.j1]\nmodel = "coulomb_viscous"\n[joints.j1.params]\nFc = 1.0\n', "sigma2"),
        ('[joints.j1]\nmodel = "coulomb_viscous"\n[joints.j1.params]\nFc = 1.0\nsigma2 = "x"\n',
         "must be a number"),
    ],
)
def test_bad_friction_file(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    if text is not None:
        path.write_text(text)
    with pytest.raises(FrictionError, match=match) as err:
        load_friction(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_failed_write_leaves_no_file(tmp_path):
    fs = _set()
    fs.provenance["bad"] = object()  # not TOML-serializable
    with pytest.raises(TypeError):
        write_friction(tmp_path / "f.toml", fs)
    assert list(tmp_path.iterdir()) == []
