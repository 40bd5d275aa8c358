"""Parameter distributions: reproducible draws, the moments they claim, sigma points, and the
traceable parameter check the ensembles rely on."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxtruck as jt
from jaxtruck.uncertainty import (
    PAPER_PARAMETERS,
    LogNormal,
    MultivariateNormal,
    Normal,
    Uniform,
    sigma_points,
)


P = jt.TruckParams.nominal()
N = 40_000


def _moments(dist, key=0):
    v = np.asarray(dist.sample_values(jax.random.key(key), N))
    return v, v.mean(axis=0), np.cov(v.T)


def test_same_key_same_samples_bit_for_bit():
    d = Uniform.relative(P, PAPER_PARAMETERS, 0.1)
    a = jax.tree.leaves(d.sample(jax.random.key(3), 50))
    b = jax.tree.leaves(d.sample(jax.random.key(3), 50))
    c = np.asarray(d.sample_values(jax.random.key(4), 50))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(np.asarray(d.sample_values(jax.random.key(3), 50)), c)


def test_sample_is_a_parameter_batch_with_only_the_named_leaves_changed():
    d = Normal.relative(P, ("trailer.m", "axles.trailer.sigma"), 0.05)
    key = jax.random.key(0)
    batch, values = d.sample(key, 7), np.asarray(d.sample_values(key, 7))
    assert all(np.shape(leaf)[0] == 7 for leaf in jax.tree.leaves(batch))
    np.testing.assert_array_equal(np.asarray(batch.trailer.m), values[:, 0])
    np.testing.assert_array_equal(np.asarray(batch.axles.sigma)[:, 2], values[:, 1])
    np.testing.assert_array_equal(np.asarray(batch.axles.sigma)[:, :2],
                                  np.broadcast_to(np.asarray(P.axles.sigma)[:2], (7, 2)))
    np.testing.assert_array_equal(np.asarray(batch.tractor.m), float(P.tractor.m))


@pytest.mark.parametrize("eps", [0.05, 0.15])
def test_relative_uniform_is_the_papers_box_with_its_moments(eps):
    d = Uniform.relative(P, PAPER_PARAMETERS, eps)
    mu = np.asarray(P.values(PAPER_PARAMETERS))
    v, mean, cov = _moments(d)
    assert (v >= mu * (1 - eps)).all() and (v <= mu * (1 + eps)).all()
    var = (2 * eps * mu) ** 2 / 12  # the variance of U(a, b): (b - a)^2 / 12
    se = np.sqrt(var / N)
    assert np.all(np.abs(mean - mu) < 5 * se)
    np.testing.assert_allclose(np.diag(cov), var, rtol=0.03)
    np.testing.assert_allclose(np.asarray(d.covariance()), np.diag(var), rtol=1e-12)


def test_normal_lognormal_and_multivariate_normal_moments():
    names = ("trailer.m", "trailer.h", "axles.trailer.C_alpha")
    mu = np.asarray(P.values(names))
    _, mean, cov = _moments(Normal.relative(P, names, 0.1))
    np.testing.assert_allclose(mean, mu, rtol=3e-3)
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), 0.1 * mu, rtol=0.03)
    ln = LogNormal.relative(P, names, 0.2)
    v, mean, cov = _moments(ln)
    assert (v > 0).all()
    np.testing.assert_allclose(mean, mu, rtol=5e-3)  # mean at the nominal value
    np.testing.assert_allclose(np.sqrt(np.diag(cov)) / mean, 0.2, rtol=0.03)
    np.testing.assert_allclose(np.asarray(ln.mean()), mu, rtol=1e-12)
    s = 0.05 * mu
    corr = np.array([[1.0, 0.6, -0.3], [0.6, 1.0, 0.2], [-0.3, 0.2, 1.0]])
    C = corr * np.outer(s, s)
    _, mean, cov = _moments(MultivariateNormal(P, names, mu, C))
    np.testing.assert_allclose(mean, mu, rtol=2e-3)
    np.testing.assert_allclose(cov / np.outer(s, s), corr, atol=0.03)


def test_bad_distributions_name_the_parameter():
    with pytest.raises(jt.ParameterError, match="trailer.mass"):
        Uniform.relative(P, ("trailer.mass",), 0.1)
    with pytest.raises(jt.ParameterError, match=r"trailer.h .*\[m\]"):
        Uniform(P, ("trailer.h",), 2.0, 1.9)
    with pytest.raises(jt.ParameterError, match="eps"):
        Uniform.relative(P, ("trailer.h",), -0.1)
    with pytest.raises(jt.ParameterError, match="tractor.Ixz"):
        Uniform.relative(P, ("tractor.Ixz",), 0.1)  # nominal 0: a relative box is empty
    with pytest.raises(jt.ParameterError, match="positive definite"):
        MultivariateNormal(P, ("trailer.m", "trailer.h"), [3.2e4, 1.95], [[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(jt.ParameterError, match="twice"):
        Normal.relative(P, ("trailer.m", "trailer.m"), 0.1)
    with pytest.raises(jt.ParameterError, match=r"std must be > 0 .*trailer.h = 0.0 \[m\]"):
        Normal(P, ("trailer.m", "trailer.h"), [3.2e4, 1.95], [100.0, 0.0])
    with pytest.raises(jt.ParameterError, match=r"\(0, 1\)"):
        Uniform.relative(P, ("trailer.m",), 1.0)
    with pytest.raises(jt.ParameterError, match="2 values for 1 names"):
        P.with_values(("trailer.m",), np.array([1.0, 2.0]))


@pytest.mark.parametrize("dist", [Uniform.relative(P, PAPER_PARAMETERS, 0.1),
                                  MultivariateNormal(P, ("trailer.m", "trailer.h"),
                                                     [3.2e4, 1.95], [[4e6, 50.0], [50.0, 0.01]])])
def test_sigma_points_reproduce_mean_and_covariance(dist):
    pts, w = sigma_points(dist)
    pts, w = np.asarray(pts), np.asarray(w)
    mu, C = np.asarray(dist.mean()), np.asarray(dist.covariance())
    assert pts.shape == (2 * mu.size + 1, mu.size) and abs(w.sum() - 1) < 1e-12
    np.testing.assert_allclose(w @ pts, mu, rtol=1e-12)
    d = pts - mu
    np.testing.assert_allclose(np.einsum("i,ij,ik->jk", w, d, d), C, rtol=1e-9,
                               atol=1e-12 * np.abs(C).max())
    if isinstance(dist, Uniform):  # kappa = 1.8 - P keeps the points inside the box
        lo, hi = (np.asarray(b) for b in dist.bounds())
        assert ((pts >= lo) & (pts <= hi)).all()


def test_is_valid_agrees_with_validate():
    rng = np.random.default_rng(0)
    names = P.leaf_names()
    is_valid = eqx.filter_jit(lambda p: p.is_valid())
    assert bool(is_valid(P))
    for _ in range(150):
        name = names[rng.integers(len(names))]
        value = rng.choice([np.nan, -1.0, 0.0, 1e-3, float(P.get(name)) * 1.5])
        q = P.set(name, value)
        try:
            q.validate()
            expected = True
        except jt.ParameterError:
            expected = False
        assert bool(is_valid(q)) == expected, (name, value)
    batch = jax.vmap(lambda m: P.set("trailer.m", m))(jnp.array([3e4, jnp.nan, -1.0, 1e4]))
    np.testing.assert_array_equal(np.asarray(jax.vmap(lambda p: p.is_valid())(batch)),
                                  [True, False, False, True])
