"""The frozen-time linearisation and the closed-loop eigenvalues against known answers and an
independent implementation.

The independent path is :mod:`clfstudy.sim.reference` (SciPy's solve_ivp for the trajectory, brentq for
phi, the paper's quotient form of law (10)) with the plant written out here from the spec's
equations, differenced with numpy: nothing of the engine's kernels.
"""
import math

import numpy as np
import pytest

import clfstudy
from clfstudy.sim.aircraft import resolve
from clfstudy.sim.linear import eigenvalues_at, linearize_at, run_eigenvalues
from clfstudy.sim.reference import reference_control, simulate_reference
from clfstudy.trajectory import STATE_NAMES

G = 9.81
KNOWN_TIMES = (1.0, 8.0, 15.7)
KNOWN_ZERO_DYNAMICS = (0.1062, 0.1621, 0.1521)


def _plant(params, model, y, dm, rate, thrust):
    """The plant (1) with (2) or (3) in still air, as the spec writes it."""
    v, theta, alpha, q, h, dP = y
    rho = params.rho_scale * 1.2256 * (1 - 0.2257e-4 * h) ** 4.256
    m, S, l = params.mass, params.wing_area, params.chord
    CY = params.CY_alpha * math.sin(2 * alpha) + (params.CY_dm * dm if model == "full" else 0.0)
    CX = params.CX0 + params.k * CY ** 2
    Cm = params.Cm_alpha * math.sin(2 * alpha) + params.Cm_dm * dm + params.Cm_q * l / v * q
    dv = thrust / m * math.cos(alpha + dP) - 0.5 * rho * v * v * S * CX / m - G * math.sin(theta)
    dth = thrust / (m * v) * math.sin(alpha + dP) + 0.5 * rho * v * S * CY / m - G * math.cos(theta) / v
    dq = (0.5 * rho * v * v * S * l * Cm + thrust * (params.y_P + params.x_P * math.sin(dP))) / params.Izz
    return np.array([dv, dth, q - dth, dq, v * math.sin(theta), rate])


def _law(params, t, y, thrust):
    u = reference_control(t, np.asarray(y), params, thrust)
    return np.array([u["dm_cmd"], u["dP_rate_cmd"]])


def independent_linearization(params, model, t, y, step=1e-7):
    """(A_cl, A_plant, B, K) by numpy central differences of the reference equations."""
    thrust = params.schedule[0][1]
    y = np.asarray(y, dtype=float)
    u0 = _law(params, t, y, thrust)
    scale = np.maximum(np.abs(y), [1.0, 1.0, 1.0, 1.0, 1000.0, 1.0]) * step
    A_cl, A_pl, K = np.empty((6, 6)), np.empty((6, 6)), np.empty((2, 6))
    for j in range(6):
        yp, ym = y.copy(), y.copy()
        yp[j] += scale[j]
        ym[j] -= scale[j]
        up, um = _law(params, t, yp, thrust), _law(params, t, ym, thrust)
        A_cl[:, j] = (_plant(params, model, yp, *up, thrust) - _plant(params, model, ym, *um, thrust)) \
            / (2 * scale[j])
        A_pl[:, j] = (_plant(params, model, yp, *u0, thrust) - _plant(params, model, ym, *u0, thrust)) \
            / (2 * scale[j])
        K[:, j] = (up - um) / (2 * scale[j])
    B = np.empty((6, 2))
    for c in range(2):
        d = np.zeros(2)
        d[c] = 1e-6
        B[:, c] = (_plant(params, model, y, *(u0 + d), thrust) - _plant(params, model, y, *(u0 - d), thrust)) / 2e-6
    return A_cl, A_pl, B, K


def reference_states(case, model, times):
    """States of the independent trajectory (solve_ivp, DOP853, rtol 1e-11) at output times."""
    params = resolve(case or {})
    ref = simulate_reference(params, model, rtol=1e-11, atol=1e-11)
    index = np.rint(np.asarray(times) / params.dt_out).astype(int)
    return params, ref["t"][index], ref["y"][index]


def sorted_eig(A):
    e = np.linalg.eigvals(A)
    return e[np.lexsort((e.imag, e.real))]


@pytest.mark.parametrize("k", range(3))
def test_simplified_nominal_known_answer(k):
    # a3 = -4 and a4 = -1, one zero (the altitude) and the speed mode = the zero dynamics of S
    t = KNOWN_TIMES[k]
    eig = clfstudy.closed_loop_eigenvalues(None, "simplified", [t])[0]
    assert np.isfinite(eig).all()
    assert np.min(np.abs(eig - (-4.0))) < 1e-3
    assert np.min(np.abs(eig - (-1.0))) < 1e-3
    assert np.sum(np.abs(eig) < 1e-3) == 1
    top = eig[-1]
    assert abs(top.imag) == 0.0 and top.real > 0.05
    assert top.real == pytest.approx(KNOWN_ZERO_DYNAMICS[k], abs=1e-3)
    zd = clfstudy.zero_dynamics(None, "simplified", [t])[0]
    assert top.real == pytest.approx(zd, abs=1e-3)


def test_full_nominal_known_answer():
    eig = clfstudy.closed_loop_eigenvalues(None, "full", [1.0])[0]
    assert eig[-1].real == pytest.approx(0.097, abs=1e-3)
    assert eig[-1].imag == 0.0


def test_cy_dm_zero_full_equals_simplified():
    case = {"aircraft": {"CY_dm": 0.0}}
    for t in (1.0, 8.0, 20.0):
        s, f = clfstudy.linearize(case, "simplified", t), clfstudy.linearize(case, "full", t)
        assert s.valid and f.valid
        for name in ("A", "A_plant", "B", "K"):
            np.testing.assert_array_equal(getattr(f, name), getattr(s, name))


def test_pieces_compose_and_name_the_states():
    lin = clfstudy.linearize({"aircraft": {"CY_dm": 0.6}}, "full", 4.0)
    assert lin.valid
    assert lin.state_names == ("v", "theta", "alpha", "q", "h", "dP")
    assert lin.control_names == ("dm", "dP_rate")
    assert lin.A.shape == (6, 6) and lin.B.shape == (6, 2) and lin.K.shape == (2, 6)
    np.testing.assert_allclose(lin.A, lin.A_plant + lin.B @ lin.K, rtol=0, atol=1e-7 * np.abs(lin.A).max())
    # the nozzle rate is the nozzle's derivative, exactly
    np.testing.assert_allclose(lin.B[:, 1], [0, 0, 0, 0, 0, 1], atol=1e-9)


INDEPENDENT_CASES = [
    ({"aircraft": {"mass": 9400.0}}, "simplified", (2.5, 6.0)),
    ({"aircraft": {"mass": 9250.0, "CY_dm": 0.5}}, "full", (3.0, 11.0)),
    ({"aircraft": {"CY_dm": 1.0}}, "full", (1.7, 3.6)),
    ({"aircraft": {"CY_dm": 0.15}, "engine": {"thrust": 45300.0}}, "full", (12.3, 17.5)),
    ({"initial": {"q": 0.02}, "aircraft": {"mass": 9200.0}}, "full", (0.8, 9.9)),
]


@pytest.mark.parametrize("case, model, times", INDEPENDENT_CASES)
def test_against_independent_linearization(case, model, times):
    params, t, Y = reference_states(case, model, times)
    lin = linearize_at(params, model, t, Y)
    eig, valid = eigenvalues_at(params, model, t, Y)
    for k in range(len(t)):
        A_cl, A_pl, B, K = independent_linearization(params, model, t[k], Y[k])
        assert lin.valid[k] and valid[k]
        scale = np.abs(A_cl).max()
        np.testing.assert_allclose(lin.A[k], A_cl, rtol=0, atol=1e-6 * scale)
        np.testing.assert_allclose(lin.A_plant[k], A_pl, rtol=0, atol=1e-6 * np.abs(A_pl).max())
        np.testing.assert_allclose(lin.B[k], B, rtol=0, atol=1e-6 * np.abs(B).max())
        np.testing.assert_allclose(lin.K[k], K, rtol=0, atol=1e-6 * np.abs(K).max())
        np.testing.assert_allclose(eig[k], sorted_eig(A_cl), rtol=0, atol=1e-5)
    # and along the engine's own run: the same figures to integration accuracy
    public = clfstudy.closed_loop_eigenvalues(case, model, t)
    np.testing.assert_allclose(public, eig, rtol=0, atol=1e-4)


def test_spectra_of_a_run_from_its_samples():
    # the reusable piece: a run's stored samples, no second simulation; NaN rows exactly where a
    # limit is active or phi infeasible (the full nominal run holds the nozzle at -20 deg)
    params = resolve({})
    run = clfstudy.simulate(params, "full")
    index = np.arange(0, len(run), 20)
    times, eig, valid = run_eigenvalues(params, run, index)
    np.testing.assert_allclose(times, index * params.dt_out)
    limited = run["dm_limited"][index] | run["dP_limited"][index] | run["infeasible"][index]
    assert limited.any() and (~limited).any()
    np.testing.assert_array_equal(valid, ~limited)
    assert np.isnan(eig[~valid]).all() and np.isfinite(eig[valid]).all()
    states = np.column_stack([run[name][index] for name in STATE_NAMES])
    direct, _ = eigenvalues_at(params, "full", run["t"][index], states)
    np.testing.assert_array_equal(direct, eig)
    # not reached: past the end of the run's samples
    _, eig2, valid2 = run_eigenvalues(params, run, np.array([len(run) + 3]))
    assert not valid2[0] and np.isnan(eig2).all()


def test_not_reached_and_study_case():
    # a run that departs early: the rows after its end are NaN; a study's Case is taken as it is
    case = {"engine": {"schedule": [[0.0, 45200.0], [2.0, 1000.0]]}}
    run = clfstudy.simulate(case, "full")
    assert run.status != "completed" and run.t_final < 25.0
    late = run.t_final + 1.0
    eig = clfstudy.closed_loop_eigenvalues(case, "full", [1.0, late, 1.0])
    assert np.isfinite(eig[0]).all() and np.isnan(eig[1]).all()
    np.testing.assert_array_equal(eig[0], eig[2])
    assert not clfstudy.linearize(case, "full", late).valid
    from clfstudy.study import check_case, make_case

    one = make_case(check_case(case), 0)
    np.testing.assert_array_equal(clfstudy.closed_loop_eigenvalues(one, "full", [1.0, late]), eig[:2])


def test_bad_input():
    with pytest.raises(ValueError, match="t_end"):
        clfstudy.closed_loop_eigenvalues(None, "full", [40.0])
    with pytest.raises(ValueError, match="model"):
        clfstudy.linearize(None, "fll", 1.0)
    with pytest.raises(clfstudy.study.StudyError):
        clfstudy.linearize({"aircraft": {"mas": 1.0}}, "full", 1.0)


# ---- loop-at-a-time margins ------------------------------------------------------------------

def test_margin_routine_known_answer():
    # L(s) = (5 s + 4) / s^2: |L| = 1 at w^4 = 25 w^2 + 16, PM = atan(5 w / 4), no phase crossover
    from clfstudy.sim.margins import ss_margins

    wc = math.sqrt((25 + math.sqrt(625 + 64)) / 2)
    pm = math.degrees(math.atan(5 * wc / 4))
    for A, B, C in ((np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([0.0, 1.0]), np.array([4.0, 5.0])),
                    (np.zeros((2, 2)) + np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([4.0, 5.0]),
                     np.array([0.0, 1.0]))):  # two realisations
        m = ss_margins(A, B, C)
        assert m.phase_margin_deg == pytest.approx(81.0, abs=0.05)
        assert m.crossover_rad_s == pytest.approx(5.06, abs=0.005)
        assert m.delay_margin_s == pytest.approx(0.279, abs=5e-4)
        assert m.phase_margin_deg == pytest.approx(pm, abs=1e-8)
        assert m.crossover_rad_s == pytest.approx(wc, rel=1e-9)
        assert m.delay_margin_s == pytest.approx(math.radians(pm) / wc, rel=1e-9)
        assert m.phase_crossovers_rad_s == ()
        assert m.gain_margin_upper_db == math.inf and m.gain_margin_lower_db == -math.inf


def test_margin_routine_gain_margin_and_two_crossovers():
    from clfstudy.sim.margins import ss_margins

    # L(s) = 2 / (s + 1)^3: phase crossover at sqrt(3) rad/s where |L| = 2 / 8
    A = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    m = ss_margins(A, np.array([0.0, 0.0, 2.0]), np.array([1.0, 0.0, 0.0]))
    assert m.phase_crossovers_rad_s == pytest.approx((math.sqrt(3.0),), rel=1e-9)
    assert m.gain_margin_upper_db == pytest.approx(20 * math.log10(4.0), rel=1e-9)
    assert m.gain_margin_lower_db == -math.inf and m.gain_margin_db == m.gain_margin_upper_db
    # a lag 0.5 / (s + 0.1) plus a resonance 0.6 s / (s^2 + 0.2 s + 25) that peaks at |L| = 3:
    # three gain crossovers; the delay margin is the min over them of PM / w
    A2 = np.array([[-0.1, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -25.0, -0.2]])
    sys_b, sys_c = np.array([1.0, 0.0, 1.0]), np.array([0.5, 0.0, 0.6])
    m2 = ss_margins(A2, sys_b, sys_c)
    assert len(m2.gain_crossovers_rad_s) == 3
    per = []
    for w in m2.gain_crossovers_rad_s:
        L = complex(sys_c @ np.linalg.solve(1j * w * np.eye(3) - A2, sys_b.astype(complex)))
        assert abs(L) == pytest.approx(1.0, abs=1e-9)
        pm_w = (math.degrees(np.angle(L)) + 360.0) % 360.0 - 180.0
        per.append((pm_w, w))
    assert m2.phase_margin_deg == pytest.approx(min(p for p, _ in per), abs=1e-8)
    assert m2.delay_margin_s == pytest.approx(min(math.radians(p % 360) / w for p, w in per), rel=1e-9)


@pytest.mark.parametrize("model, loop, pm, wc", [
    ("simplified", "dm", 85.3, 4.45), ("simplified", "dP_rate", 81.2, 2.70), ("full", "dm", 86.1, 4.46)])
def test_loop_margins_known_answers(model, loop, pm, wc):
    m = clfstudy.loop_margins(None, model, 1.0, loop)
    assert m.valid
    assert m.phase_margin_deg == pytest.approx(pm, abs=1.0)
    assert m.crossover_rad_s == pytest.approx(wc, abs=0.1)


def _control_margins(A_o, B_l, C_l):
    """python-control's figures on the same loop: stability_margins on a dense frequency response
    and disk_margins (an independent implementation of the margins)."""
    import control

    sys = control.ss(A_o, B_l[:, None], C_l[None, :], 0.0)
    w = np.logspace(-3, 2.5, 5501)  # from the frozen-time loops' floor (FROZEN_FREQUENCY_FLOOR)
    response = sys.frequency_response(w)
    gm, pm, _, _, wgc, _ = control.stability_margins(control.frd(response.complex, w))
    dm, _, _ = control.disk_margins(sys, w)
    return pm, wgc, gm, dm


@pytest.mark.parametrize("case, model, t", [
    ({"aircraft": {"mass": 9400.0}}, "simplified", 6.0),
    ({"aircraft": {"mass": 9250.0, "CY_dm": 0.5}}, "full", 11.0),
    ({"aircraft": {"CY_dm": 1.0}}, "full", 1.7),
    (None, "full", 1.0),
])
def test_loop_margins_against_independent_linearization_and_python_control(case, model, t):
    from clfstudy.sim.margins import loop_margins_at

    params, ts, Y = reference_states(case, model, [t])
    A_cl, A_pl, B, K = independent_linearization(params, model, ts[0], Y[0])
    lin = linearize_at(params, model, ts, Y)[0]
    for c, loop in enumerate(("dm", "dP_rate")):
        o = 1 - c
        A_o = A_pl + np.outer(B[:, o], K[o])
        pm, wgc, gm, dm = _control_margins(A_o, B[:, c], -K[c])
        ours = loop_margins_at(lin, loop)
        assert ours.phase_margin_deg == pytest.approx(pm, abs=0.02)
        assert ours.crossover_rad_s == pytest.approx(wgc, rel=1e-3)
        assert ours.disk_margin == pytest.approx(dm, rel=2e-3)
        # python-control's gm is the gain factor of the first phase crossover (inf for none)
        if math.isinf(gm):
            assert ours.phase_crossovers_rad_s == () or ours.gain_margin_upper_db == math.inf
        else:
            assert -20 * math.log10(1 / gm) in (pytest.approx(ours.gain_margin_upper_db, abs=0.05),
                                                pytest.approx(ours.gain_margin_lower_db, abs=0.05))
        # closing the broken loop gives back the closed loop
        np.testing.assert_allclose(sorted_eig(A_o - np.outer(B[:, c], -K[c])), sorted_eig(A_cl), atol=1e-6)


def test_loop_margins_not_valid_and_bad_loop():
    case = {"engine": {"schedule": [[0.0, 45200.0], [2.0, 1000.0]]}}
    run = clfstudy.simulate(case, "full")
    m = clfstudy.loop_margins(case, "full", run.t_final + 1.0, "dm")
    assert not m.valid and math.isnan(m.phase_margin_deg)
    with pytest.raises(ValueError, match="dP_rate"):
        clfstudy.loop_margins(None, "full", 1.0, "dP")


# ---- the per-run figures ---------------------------------------------------------------------

LINEAR_COLUMNS = ("unstable_mode_max", "time_to_double", "eigen_criterion", "phase_margin_dm",
                  "phase_margin_dP_rate", "gain_margin_dm", "gain_margin_dP_rate", "delay_margin_dm",
                  "delay_margin_dP_rate")


@pytest.fixture(scope="module")
def nominal_pair():
    return clfstudy.run_pair(None)


def test_run_figures_are_the_worst_over_the_valid_candidate_times(nominal_pair):
    from clfstudy.adequacy import canonical_times
    from clfstudy.runsummary import MARGIN_TIMES

    params = resolve({})
    times = np.rint(canonical_times(params.t_end) / params.dt_out) * params.dt_out
    assert len(times) == 24 and times[0] == pytest.approx(0.05 * 31.4, abs=0.03)
    for row in nominal_pair.runs:
        model = row["model"]
        run = nominal_pair.trajectories[model]
        k = np.rint(times / params.dt_out).astype(int)
        valid = ~(run["dm_limited"][k] | run["dP_limited"][k] | run["infeasible"][k])
        eig = clfstudy.closed_loop_eigenvalues(None, model, times)
        np.testing.assert_array_equal(np.isfinite(eig).all(axis=1), valid)
        top = float(np.nanmax(eig.real))
        assert row["unstable_mode_max"] == pytest.approx(top, abs=1e-4)
        assert row["time_to_double"] == pytest.approx(math.log(2) / top, rel=1e-3)
        assert 3.0 < row["time_to_double"] < 6.0  # a speed mode that doubles in seconds
        assert row["eigen_criterion"] is False  # against the Level 3 floor of 55 s
        at = np.rint(np.linspace(0, 23, MARGIN_TIMES)).astype(int)
        for loop in ("dm", "dP_rate"):
            found = [clfstudy.loop_margins(None, model, float(times[i]), loop) for i in at if valid[i]]
            assert found
            assert row[f"phase_margin_{loop}"] == pytest.approx(min(m.phase_margin_deg for m in found), abs=0.01)
            assert row[f"delay_margin_{loop}"] == pytest.approx(min(m.delay_margin_s for m in found), rel=1e-3)
            gm = min((m.gain_margin_db for m in found), key=abs)
            assert row[f"gain_margin_{loop}"] == pytest.approx(gm, abs=0.01) or gm == row[f"gain_margin_{loop}"]
            assert row[f"phase_margin_{loop}"] > 75.0  # margins look excellent all the same
        for name in LINEAR_COLUMNS:  # mirrored in the pair
            assert nominal_pair.pair[f"{name}_{model}"] == row[name]


def test_eigen_criterion_is_the_level3_floor(monkeypatch):
    import clfstudy.runsummary as rs

    params = resolve({})
    run = clfstudy.simulate(params, "simplified")
    from clfstudy.run.pipeline import candidate_index

    index = candidate_index(params)
    fig = rs.linear_figures(params, run, index, margins=False)
    assert fig["eigen_criterion"] is False and rs.LEVEL3_TIME_TO_DOUBLE == 55.0
    monkeypatch.setattr(rs, "LEVEL3_TIME_TO_DOUBLE", fig["time_to_double"] * 0.999)
    assert rs.linear_figures(params, run, index, margins=False)["eigen_criterion"] is True
    monkeypatch.setattr(rs, "LEVEL3_TIME_TO_DOUBLE", fig["time_to_double"] * 1.001)
    assert rs.linear_figures(params, run, index, margins=False)["eigen_criterion"] is False
    # margins off: null margins, the same eigenvalue figures
    on = rs.linear_figures(params, run, index)
    for name in LINEAR_COLUMNS[3:]:
        assert math.isnan(fig[name]) and not math.isnan(on[name])
    assert on["unstable_mode_max"] == fig["unstable_mode_max"]
    # no valid time (the run did not reach any): unknown, not passed
    none = rs.linear_figures(params, run, np.array([len(run) + 5]))
    assert none["eigen_criterion"] is None and math.isnan(none["unstable_mode_max"])


def test_linear_columns_have_units_and_types():
    from clfstudy.store.tables import column_type, unit_of

    expected = {"unstable_mode_max": "1/s", "time_to_double": "s", "eigen_criterion": "bool",
                "phase_margin_dm": "deg", "phase_margin_dP_rate": "deg", "gain_margin_dm": "dB",
                "gain_margin_dP_rate": "dB", "delay_margin_dm": "s", "delay_margin_dP_rate": "s"}
    for name, unit in expected.items():
        for column in (name, f"{name}_simplified", f"{name}_full"):
            assert unit_of(column) == unit, column
    assert str(column_type("eigen_criterion")) == "bool"
    assert str(column_type("eigen_criterion_full")) == "bool"


# ---- adequacy.margins: false -----------------------------------------------------------------

def _study(adequacy=None):
    from clfstudy.study import study_from_mapping

    data = {"name": "lin", "base": {"simulation": {"t_end": 4.0, "dt_out": 0.05}},
            "grid": {"aircraft.CY_dm": [0.3, 0.6]}}
    if adequacy is not None:
        data["adequacy"] = adequacy
    return study_from_mapping(data)


def test_margins_switch_is_validated_and_hashed():
    on, off = _study(), _study({"margins": False})
    assert on.margins is True and off.margins is False
    assert _study({"margins": True}).study_hash == on.study_hash != off.study_hash
    with pytest.raises(clfstudy.study.StudyError, match=r"adequacy\.margins.*expected true or false"):
        _study({"margins": "no"})
    with pytest.raises(clfstudy.study.StudyError, match="margins"):
        _study({"margin": False})  # the nearest valid name
    from clfstudy.studyschema import study_schema

    assert study_schema()["properties"]["adequacy"]["properties"]["margins"]["type"] == "boolean"


def test_margins_off_in_a_study_stores_null_margins(tmp_path):
    out = tmp_path / "off"
    summary = clfstudy.run_study(_study({"margins": False}), out, backend="serial")
    assert summary.exit_code == 0
    res = clfstudy.load(out)
    runs, pairs = res.runs, res.pairs
    assert runs["phase_margin_dm"].isna().all() and runs["delay_margin_dP_rate"].isna().all()
    assert runs["unstable_mode_max"].notna().all() and (runs["unstable_mode_max"] > 0).all()
    assert runs.attrs["units"]["phase_margin_dm"] == "deg"
    assert runs.attrs["units"]["unstable_mode_max"] == "1/s"
    assert pairs.attrs["units"]["gain_margin_dm_full"] == "dB"
    assert pairs["phase_margin_dm_full"].isna().all()
    np.testing.assert_allclose(pairs["unstable_mode_max_full"].to_numpy(),
                               runs[runs["model"] == "full"]["unstable_mode_max"].to_numpy())
    assert str(runs["eigen_criterion"].dtype) in ("bool", "boolean", "object")
    # the in-memory path agrees with the stored one
    one = clfstudy.run_pair(_study().cases[0], margins=False)
    assert math.isnan(one.runs[0]["phase_margin_dm"])
    assert one.runs[0]["unstable_mode_max"] == pytest.approx(float(runs["unstable_mode_max"].iloc[0]))


# ---- the report's linear_analysis page -----------------------------------------------------------

def test_report_page_and_case_table(tmp_path):
    from clfstudy.report.build import build_report
    from clfstudy.report.context import make_context
    from clfstudy.report.linear import LEVEL3_RATE, fig_linear_analysis, linear_sentence
    from clfstudy.report.registry import CAPTIONS, FIGURES

    assert "linear_analysis" in FIGURES and "linear_analysis" in CAPTIONS
    out = tmp_path / "res"
    clfstudy.run_study(_study(), out, backend="serial")
    ctx = make_context(clfstudy.load(out))
    fig = fig_linear_analysis(ctx)
    assert fig is not None
    axes = fig.get_axes()
    # the Level 3 line on both spectra panels, at ln 2 / 55 s
    for ax in axes[:2]:
        assert any(np.allclose(line.get_ydata(), LEVEL3_RATE) for line in ax.get_lines())
    title = fig._suptitle.get_text()
    # the sentence is computed from the numbers drawn: the nominal case's fastest doubling
    nominal = ctx.roles["nominal"]
    runs = ctx.runs[ctx.runs["case_id"] == nominal]
    from clfstudy.report import linear as page

    along = page._along(ctx, nominal)
    sentence = linear_sentence(along, ctx.runs)
    assert sentence.replace("\n", " ") in title.replace("\n", " ")
    fastest = max(float(np.nanmax(page._top(d["eig"]))) for d in along.values())
    assert f"doubles in {math.log(2) / fastest:.1f} s" in sentence
    assert f"{len(ctx.runs)} of {len(ctx.runs)} runs fail the eigenvalue criterion" in sentence
    assert "classical margins do not see the unstable mode" in sentence
    # the 4 s horizon's own per-run figures agree with the page's fastest doubling over the runs shown
    assert float(runs["time_to_double"].min()) == pytest.approx(math.log(2) / fastest, rel=0.05)
    files = build_report(out, formats=("html",))
    html_text = next(p for p in files if p.suffix == ".html").read_text(encoding="utf-8")
    assert "t2 simplified [s]" in html_text and "PM full [deg]" in html_text
    assert 'id="linear_analysis"' in html_text
