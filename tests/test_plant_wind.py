"""Wind: MIL-F-8785C scales, Dryden variances and correlations, exact discretisation, seeding.

Statistical checks use M independent streams sampled at fixed times, so each estimate is a
mean of M independent products; bounds are 5 standard errors (two-sided false-alarm
probability below 1e-6 per check).
"""

import math

import numpy as np
import pytest

from tiltcopter.plant import (STREAM_WIND, Wind, draw_normals, dryden_low_altitude, vehicle_rngs, wind_filter,
                              wind_initial_state, wind_step, wind_velocity_W)
from tiltcopter.plant.wind import FT

M = 20000


def test_mil_f_8785c_low_altitude_closed_forms():
    # at 1000 ft, 0.177 + 0.000823 h = 1: sigma_u = sigma_w and L_u = L_w = h
    s, L = dryden_low_altitude(1000 * FT, 10.0)
    assert np.allclose(s, [1.0, 1.0, 1.0]) and np.allclose(L, 304.8)
    s, L = dryden_low_altitude(50 * FT, 8.0)
    d = 0.177 + 0.000823 * 50
    assert s[2] == pytest.approx(0.8) and s[0] == pytest.approx(0.8 / d**0.4)
    assert L[2] == pytest.approx(50 * FT) and L[0] == pytest.approx(50 / d**1.2 * FT)
    # below 10 ft the scales are those of 10 ft
    assert np.allclose(dryden_low_altitude(0.5, 8.0)[1], dryden_low_altitude(10 * FT, 8.0)[1])


def _streams(wind, dt, n_steps, seed0=0):
    filt = wind_filter(wind, dt)
    rngs = vehicle_rngs(range(seed0, seed0 + M), STREAM_WIND)
    x = wind_initial_state(filt, draw_normals(rngs, (5,)))
    out = [filt.C @ x.T]
    for _ in range(n_steps):
        x = wind_step(x, draw_normals(rngs, (5,)), filt)
        out.append(filt.C @ x.T)
    return filt, np.array(out)  # (n_steps+1, 3, M) gust in wind axes


def test_dryden_variance_and_autocorrelation():
    wind = Wind(mean_W=(5.0, 0.0, 0.0), turbulence="dryden", altitude=10.0)
    sigma, L = dryden_low_altitude(10.0, 5.0)
    V = 5.0
    T = L / V
    dt = T[2] / 10  # the vertical scale is the shortest
    filt, g = _streams(wind, dt, 20)
    # stationary from the start: the variance of every axis at t = 0 and later is sigma^2
    for k in (0, 20):
        var = (g[k] ** 2).mean(axis=1)
        assert np.all(np.abs(var / sigma**2 - 1) < 5 * math.sqrt(2 / M))
    # autocorrelation at lags tau: u exp(-tau/T), v and w (1 - tau/(2T)) exp(-tau/T)
    for k in (5, 10, 20):
        tau = k * dt
        rho = (g[0] * g[k]).mean(axis=1) / sigma**2
        expected = np.array([math.exp(-tau / T[0]),
                             (1 - tau / (2 * T[1])) * math.exp(-tau / T[1]),
                             (1 - tau / (2 * T[2])) * math.exp(-tau / T[2])])
        assert np.all(np.abs(rho - expected) < 5 * np.sqrt((1 + expected**2) / M))
    # the three axes are independent
    c = (g[10, 0] * g[10, 2]).mean() / (sigma[0] * sigma[2])
    assert abs(c) < 5 / math.sqrt(M)


def test_discretisation_is_exact_so_statistics_do_not_depend_on_the_step():
    wind = Wind(mean_W=(3.0, 4.0, 0.0), turbulence="dryden", altitude=5.0)
    f1, f2 = wind_filter(wind, 0.01), wind_filter(wind, 0.02)
    assert np.allclose(f1.Phi @ f1.Phi, f2.Phi, rtol=1e-12, atol=1e-15)
    Q1, Q2 = f1.Gamma @ f1.Gamma.T, f2.Gamma @ f2.Gamma.T
    assert np.allclose(f1.Phi @ Q1 @ f1.Phi.T + Q1, Q2, rtol=1e-10, atol=1e-15)
    # the stationary covariance is preserved by one step
    P = f1.P0 @ f1.P0.T
    assert np.allclose(f1.Phi @ P @ f1.Phi.T + Q1, P, rtol=1e-10, atol=1e-15)
    # the gust axes follow the mean wind's heading
    assert np.allclose(f1.R_WA @ [1.0, 0.0, 0.0], [0.6, 0.8, 0.0])


def test_constant_wind_and_seeding():
    calm = wind_filter(Wind(mean_W=(2.0, -1.0, 0.0)), 0.001)
    x = wind_step(np.zeros(5), np.ones(5), calm)
    assert np.array_equal(wind_velocity_W(x, calm), [2.0, -1.0, 0.0])
    gusty = Wind(mean_W=(4.0, 0.0, 0.0), turbulence="dryden")
    filt = wind_filter(gusty, 0.01)

    def run(seeds):
        rngs = vehicle_rngs(seeds, STREAM_WIND)
        x = wind_initial_state(filt, draw_normals(rngs, (5,)))
        for _ in range(50):
            x = wind_step(x, draw_normals(rngs, (5,)), filt)
        return wind_velocity_W(x, filt)

    batch = run([11, 12, 13])
    assert np.array_equal(batch[1], run([12])[0]) and np.array_equal(run([11, 12, 13]), batch)
    assert not np.allclose(batch[0], batch[1])
    with pytest.raises(ValueError, match="dt"):
        wind_filter(gusty, 0.0)


def test_named_intensities_are_mil_f_8785c_w20_levels():
    """light / moderate / severe = W20 of 15 / 30 / 45 kt (1 kt = 1852/3600 m/s); the filter of a
    named level equals the one of its W20, and sigma_w = 0.1 W20."""
    from tiltcopter.plant.wind import W20_LEVELS, dryden_low_altitude

    kt = 1852.0 / 3600.0
    assert W20_LEVELS == {"light": 15 * kt, "moderate": 30 * kt, "severe": 45 * kt}
    for name, w20 in W20_LEVELS.items():
        a = wind_filter(Wind(turbulence="dryden", intensity=name), 1e-3)
        b = wind_filter(Wind(turbulence="dryden", w20=w20), 1e-3)
        for f in ("Phi", "Gamma", "C", "P0"):
            assert np.array_equal(getattr(a, f), getattr(b, f))
        assert dryden_low_altitude(2.0, w20)[0][2] == pytest.approx(0.1 * w20)


def test_turbulence_without_an_intensity_is_refused():
    with pytest.raises(ValueError, match="needs its intensity"):
        Wind(turbulence="dryden")
    with pytest.raises(ValueError, match="not both"):
        Wind(turbulence="dryden", w20=5.0, intensity="light")
    assert Wind(turbulence="dryden", mean_W=(3.0, 4.0, 0.0)).turbulence_w20 == 5.0


def test_mean_wind_ramps_in_linearly():
    filt = wind_filter(Wind(mean_W=(6.0, -2.0, 1.0), ramp_time=2.0), 1e-3)
    x = np.zeros(5)
    for t, r in ((0.0, 0.0), (0.5, 0.25), (1.0, 0.5), (2.0, 1.0), (7.0, 1.0)):
        np.testing.assert_allclose(wind_velocity_W(x, filt, t), r * np.array([6.0, -2.0, 1.0]), rtol=0, atol=1e-15)
    assert np.array_equal(wind_velocity_W(x, filt), [6.0, -2.0, 1.0])
