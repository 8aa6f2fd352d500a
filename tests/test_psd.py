"""Size distributions (``yadelib.psd``): exact number <-> volume conversion, moments of the
sampled diameters against the requested distribution within their statistical error
(seeded), the D10/D50/D90 quantiles on the stated basis, stratified counts, mixtures by
number and by volume, reproducibility.

The expected moments come from an independent evaluation of each density by quadrature
(scipy), not from the grid ``yadelib.psd`` integrates on."""
import math

import numpy as np
import pytest
from scipy import integrate, stats

from yadelib import psd
from yadelib.config import SizeDistribution

N_SAMPLES = 40000
Z90 = stats.norm.ppf(0.9)

TABLE = SizeDistribution(kind="discrete", basis="number",
                         diameters=(35e-6, 40e-6, 45e-6, 50e-6, 55e-6, 60e-6, 65e-6),
                         fractions=(0.037, 0.111, 0.217, 0.270, 0.217, 0.111, 0.037))


def quantile_preserving_cdf(d, d10, d50, d90, d_min, d_max):
    """The documented D10/D50/D90 distribution, written out: Phi(z), z = ln(d/D50)/s, s from
    D10 below D50 and D90 above; tails rescaled to 10 % each within the bounds."""
    lo, hi = math.log(d50 / d10) / Z90, math.log(d90 / d50) / Z90

    def F(x):
        return stats.norm.cdf(math.log(x / d50) / (lo if x < d50 else hi))

    if d <= d10:
        return 0.1 * (F(d) - F(d_min)) / (0.1 - F(d_min))
    if d >= d90:
        return 0.9 + 0.1 * (F(d) - 0.9) / (F(d_max) - 0.9)
    return F(d)


def own_basis_pdf(dist):
    """Density on the distribution's own basis (un-normalised), from scipy."""
    if dist.kind == "normal":
        return stats.norm(dist.mean, dist.std).pdf
    if dist.kind == "lognormal":
        s2 = math.log(1 + (dist.std / dist.mean) ** 2)
        return stats.lognorm(math.sqrt(s2), scale=dist.mean / math.sqrt(1 + (dist.std / dist.mean) ** 2)).pdf

    def pdf(x, h=1e-11):
        args = (dist.d10, dist.d50, dist.d90, dist.d_min, dist.d_max)
        return (quantile_preserving_cdf(x + h, *args) - quantile_preserving_cdf(x - h, *args)) / (2 * h)

    return pdf


def expected_number_moment(dist, k):
    """E[d^k] on the number basis by quadrature: a volume-basis density divided by d^3."""
    pdf = own_basis_pdf(dist)
    shift = -3 if dist.basis == "volume" else 0
    points = [x for x in (dist.d10, dist.d50, dist.d90) if x > 0]
    num = integrate.quad(lambda x: x ** (k + shift) * pdf(x), dist.d_min, dist.d_max, points=points or None,
                         epsabs=0, epsrel=1e-11, limit=200)[0]
    den = integrate.quad(lambda x: x ** shift * pdf(x), dist.d_min, dist.d_max, points=points or None,
                         epsabs=0, epsrel=1e-11, limit=200)[0]
    return num / den


CONTINUOUS = [
    SizeDistribution(kind="normal", basis="number", mean=50e-6, std=7.5e-6, d_min=35e-6, d_max=65e-6),
    SizeDistribution(kind="normal", basis="volume", mean=50e-6, std=10e-6, d_min=20e-6, d_max=80e-6),
    SizeDistribution(kind="lognormal", basis="number", mean=40e-6, std=12e-6, d_min=15e-6, d_max=100e-6),
    SizeDistribution(kind="lognormal", basis="volume", mean=40e-6, std=12e-6, d_min=15e-6, d_max=100e-6),
    SizeDistribution(kind="d10_d50_d90", basis="volume", d10=30e-6, d50=50e-6, d90=75e-6, d_min=20e-6, d_max=100e-6),
    SizeDistribution(kind="d10_d50_d90", basis="number", d10=30e-6, d50=50e-6, d90=75e-6, d_min=20e-6, d_max=100e-6),
]
IDS = [f"{c.kind}-{c.basis}" for c in CONTINUOUS]


# --------------------------------------------------------------------------- conversion


def test_number_volume_conversion_is_exact_on_a_discrete_table():
    d = np.array([10e-6, 20e-6, 40e-6])
    f = np.array([0.5, 0.3, 0.2])
    # f d^3 in units of (10 um)^3: 0.5, 2.4, 12.8; sum 15.7
    w = psd.number_to_volume(d, f)
    np.testing.assert_allclose(w, np.array([0.5, 2.4, 12.8]) / 15.7, rtol=1e-15)
    np.testing.assert_allclose(psd.volume_to_number(d, w), f, rtol=1e-15)
    by_volume = SizeDistribution(kind="discrete", basis="volume", diameters=tuple(d), fractions=tuple(w))
    diam, frac = psd.number_fractions(by_volume)
    np.testing.assert_allclose(frac, f, rtol=1e-14)
    assert psd.mean_particle_volume(by_volume) == pytest.approx(math.pi / 6 * np.sum(f * d ** 3), rel=1e-14)


def test_discrete_moments_are_the_weighted_sums():
    d, f = np.array(TABLE.diameters), np.array(TABLE.fractions)
    for k in (1, 2, 3):
        assert psd.moment(TABLE, k) == pytest.approx(np.sum(f * d ** k), rel=1e-14)
    assert psd.diameter_bounds(TABLE) == (35e-6, 65e-6)


# --------------------------------------------------------------------------- sampled moments


def assert_sample_moments(sample, expected, label):
    for k in (1, 2, 3):
        x = sample ** k
        sigma = x.std() / math.sqrt(len(x))
        assert abs(x.mean() - expected[k]) <= 4 * sigma, (
            f"{label}: E[d^{k}] sampled {x.mean():.6g}, expected {expected[k]:.6g} (sigma {sigma:.3g})")


def test_sampled_moments_of_a_discrete_table():
    rng = np.random.default_rng(11)
    d, f = np.array(TABLE.diameters), np.array(TABLE.fractions)
    sample = psd.sample_diameters(TABLE, N_SAMPLES, rng)
    assert set(np.unique(sample)) <= set(TABLE.diameters)
    assert_sample_moments(sample, {k: np.sum(f * d ** k) for k in (1, 2, 3)}, "discrete")


@pytest.mark.parametrize("dist", CONTINUOUS, ids=IDS)
def test_moments_of_continuous_distributions(dist):
    expected = {k: expected_number_moment(dist, k) for k in (1, 2, 3)}
    for k in (1, 2, 3):  # the grid the module integrates on
        assert psd.moment(dist, k) == pytest.approx(expected[k], rel=1e-5)
    rng = np.random.default_rng(5)
    sample = psd.sample_diameters(dist, N_SAMPLES, rng)
    assert dist.d_min <= sample.min() and sample.max() <= dist.d_max
    assert_sample_moments(sample, expected, f"{dist.kind}/{dist.basis} random")
    strat = psd.stratified_diameters(dist, N_SAMPLES, rng)
    assert_sample_moments(strat, expected, f"{dist.kind}/{dist.basis} stratified")


def test_truncated_normal_mean_is_the_truncated_one():
    """mean and std are the parent's: cut asymmetrically, the number mean moves (scipy)."""
    dist = SizeDistribution(kind="normal", basis="number", mean=50e-6, std=10e-6, d_min=45e-6, d_max=80e-6)
    a, b = (dist.d_min - dist.mean) / dist.std, (dist.d_max - dist.mean) / dist.std
    expected = stats.truncnorm(a, b, loc=dist.mean, scale=dist.std).mean()
    assert psd.moment(dist, 1) == pytest.approx(expected, rel=1e-6)
    assert expected > 55e-6


# --------------------------------------------------------------------------- D10 / D50 / D90


@pytest.mark.parametrize("basis", ["number", "volume"])
def test_d10_d50_d90_reproduces_its_quantiles_on_the_stated_basis(basis):
    dist = SizeDistribution(kind="d10_d50_d90", basis=basis, d10=30e-6, d50=50e-6, d90=75e-6,
                            d_min=20e-6, d_max=100e-6)
    d, f = psd.number_fractions(dist)
    w = f if basis == "number" else psd.number_to_volume(d, f)
    nodes, _ = psd.number_density_grid(dist)
    cum = np.concatenate([[0.0], np.cumsum(w)])  # at the nodes
    for q, level in ((dist.d10, 0.1), (dist.d50, 0.5), (dist.d90, 0.9)):
        assert np.interp(q, nodes, cum) == pytest.approx(level, abs=1e-6)
    # and in a seeded sample, weighting each particle by 1 (number) or d^3 (volume)
    sample = psd.sample_diameters(dist, N_SAMPLES, np.random.default_rng(3))
    weight = np.ones_like(sample) if basis == "number" else sample ** 3
    batches = np.array_split(np.arange(N_SAMPLES), 40)
    for q, level in ((dist.d10, 0.1), (dist.d50, 0.5), (dist.d90, 0.9)):
        shares = np.array([weight[i][sample[i] < q].sum() / weight[i].sum() for i in batches])
        total = weight[sample < q].sum() / weight.sum()
        assert abs(total - level) <= 4 * shares.std() / math.sqrt(len(batches)), (q, total)


# --------------------------------------------------------------------------- stratified, mixtures


@pytest.mark.parametrize("n", [37, 1000, 1001, 12345])
@pytest.mark.parametrize("basis", ["number", "volume"])
def test_stratified_counts_per_class_are_n_f_up_to_rounding(n, basis):
    dist = SizeDistribution(kind="discrete", basis=basis, diameters=TABLE.diameters, fractions=TABLE.fractions)
    f = np.array(TABLE.fractions)
    number_f = f if basis == "number" else psd.volume_to_number(np.array(TABLE.diameters), f)
    sample = psd.stratified_diameters(dist, n, np.random.default_rng(2))
    counts = np.array([np.sum(sample == d) for d in TABLE.diameters])
    assert counts.sum() == n
    assert np.all(np.abs(counts - n * number_f) < 1.0)
    if n > 100:
        assert not np.all(np.diff(sample) >= 0)  # shuffled, not sorted by class


def mixture(reference_scene, basis, fractions):
    small = {"kind": "discrete", "basis": "number", "diameters": [20e-6, 30e-6], "fractions": [0.5, 0.5]}
    large = {"kind": "discrete", "basis": "number", "diameters": [40e-6], "fractions": [1.0]}
    scene = reference_scene.with_overrides({"powder": {"fraction_basis": basis, "components": [
        {"material": "PA12_soft", "name": "large", "fraction": fractions[0], "size_distribution": large},
        {"material": "PA12_soft", "name": "small", "fraction": fractions[1], "size_distribution": small}]}})
    return scene.powder


def test_mixture_by_number_gives_the_number_shares(reference_scene):
    powder = mixture(reference_scene, "number", (0.25, 0.75))
    np.testing.assert_allclose(psd.component_number_fractions(powder), [0.25, 0.75], rtol=1e-15)
    d, comp = psd.powder_particles(powder, 4000, np.random.default_rng(1))
    assert np.sum(comp == 0) == 1000 and np.sum(comp == 1) == 3000
    assert set(d[comp == 0]) == {40e-6} and np.sum(d[comp == 1] == 20e-6) == 1500
    # number-mean diameter of the mixture: 0.25 * 40 + 0.75 * 25 um
    assert psd.mixture_mean_diameter(powder) == pytest.approx(28.75e-6, rel=1e-14)


def test_mixture_by_volume_gives_the_volume_shares(reference_scene):
    powder = mixture(reference_scene, "volume", (0.4, 0.6))
    # number shares from volume shares over mean particle volumes: 40^3 = 64000, (20^3 + 30^3)/2 = 17500
    f = np.array([0.4 / 64000, 0.6 / 17500])
    np.testing.assert_allclose(psd.component_number_fractions(powder), f / f.sum(), rtol=1e-13)
    n = 20000
    d, comp = psd.powder_particles(powder, n, np.random.default_rng(1))
    volume_share = np.sum(d[comp == 0] ** 3) / np.sum(d ** 3)
    assert volume_share == pytest.approx(0.4, abs=2e-4)  # only rounding of whole particles
    assert psd.mixture_mean_particle_volume(powder) == pytest.approx(
        math.pi / 6 * float(np.sum(f / f.sum() * np.array([64000, 17500]))) * 1e-18, rel=1e-13)


def test_sampling_is_reproducible_with_a_seed(reference_scene):
    powder = mixture(reference_scene, "volume", (0.4, 0.6))
    a = psd.powder_particles(powder, 500, np.random.default_rng(42))
    b = psd.powder_particles(powder, 500, np.random.default_rng(42))
    c = psd.powder_particles(powder, 500, np.random.default_rng(43))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])
    for dist in (TABLE, CONTINUOUS[2]):
        x = psd.sample_diameters(dist, 100, np.random.default_rng(9))
        y = psd.sample_diameters(dist, 100, np.random.default_rng(9))
        assert np.array_equal(x, y)
