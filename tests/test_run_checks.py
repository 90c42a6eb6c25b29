"""Runs refuse bad input before any work starts, naming what is wrong."""

import pytest

from modaltsb import critical_speed, load_case, run
from modaltsb.errors import CaseError, ModelError
from modaltsb.solvers.deterministic import setup, time_step

SHORT = {"bridge.n_spans": 1, "approach.length_before": 32.5,
         "approach.length_after": 32.5, "train.cars": ["trailer"]}


def test_default_cars_are_stable_to_420_kmh():
    ds = critical_speed(load_case())
    assert ds.sizes["car"] == 8
    assert float(ds.critical_speed_kmh.min()) >= 420.0


def test_run_above_critical_speed_is_refused():
    case = load_case(overrides={**SHORT, "train.cars": ["hunter"],
                                "vehicles.hunter.kind": "car23",
                                "vehicles.hunter.lambda_e": 0.4})
    v_cr = float(critical_speed(case).critical_speed_kmh[0])
    assert v_cr < case.analysis.speed_kmh
    with pytest.raises(ModelError, match=r"car 1 \(hunter\): requested speed 300\.0 km/h is "
                                         r"above its linear critical"):
        setup(case)


def test_wheels_must_stay_on_the_modelled_track():
    case = load_case(overrides={**SHORT, "approach.length_before": 5.0,
                                "approach.segment_length": 5.0, "analysis.settle_time": 0.0})
    with pytest.raises(ModelError, match=r"at t = 0\.0000 s the wheel of rail input \d+ is at "
                                         r"x = -\d+\.\d+ m, off the modelled track"):
        setup(case)


def test_the_settle_before_t0_must_stay_on_the_modelled_track():
    """The trailer's last axle stands at x = -29.875 m at t = 0 on SHORT's 32.5 m approach;
    the default settle (0.2 s at 300 km/h) puts its wheels 16.7 m further back, off the
    track: refused with the time, the wheel's place and the key, before any work (run's
    own check and setup's agree); 0.03 s (2.5 m back) fits."""
    from modaltsb.run import check_case
    case = load_case(overrides=SHORT)
    settle = case.analysis.settle_time
    assert settle == 0.2
    for check in (check_case, setup):
        with pytest.raises(ModelError, match=rf"at t = -{settle:.4f} s the wheel of rail "
                                             r"input \d+ is at x = (-\d+\.\d+) m, off the "
                                             r"modelled track \[-32\.500, "
                                             r".*analysis.run_in/settle_time") as info:
            check(case)
        x = float(str(info.value).split("is at x = ")[1].split(" m")[0])
        assert -29.875 - 300 / 3.6 * settle - 1e-3 <= x < -32.5
    rs = setup(load_case(overrides={**SHORT, "analysis.settle_time": 0.03}))
    assert rs.n_settle == 60 and rs.dt == 5e-4


def test_rigid_track_needs_a_duration():
    case = load_case(overrides={"track.kind": "rigid", "train.cars": ["trailer"]})
    with pytest.raises(CaseError, match="analysis.duration = 0: a run on rigid track"):
        setup(case)


def test_missing_profile_file(tmp_path):
    case = load_case(overrides={"track.kind": "rigid", "train.cars": ["trailer"],
                                "analysis.duration": 0.01,
                                "irregularity.profile": str(tmp_path / "nope.csv")})
    with pytest.raises(CaseError, match=r"irregularity.profile = '.*nope\.csv': file not found"):
        run(case)


def test_bad_vehicle_tables():
    with pytest.raises(CaseError, match=r"train.cars: 'tgv' is neither a \[vehicles.tgv\]"):
        load_case(overrides={"train.cars": ["tgv"]})
    with pytest.raises(CaseError, match=r"vehicles.c.kind = 'bus': allowed values"):
        load_case(overrides={"train.cars": ["c"], "vehicles.c.kind": "bus"})
    with pytest.raises(CaseError, match=r"unknown key vehicles.c.wings for kind 'car23'"):
        load_case(overrides={"train.cars": ["c"], "vehicles.c.kind": "car23",
                             "vehicles.c.wings": 2})
    with pytest.raises(CaseError, match=r"vehicles.c.m_c = True: expected a number"):
        load_case(overrides={"train.cars": ["c"], "vehicles.c.kind": "car23",
                             "vehicles.c.m_c": True})
    with pytest.raises(CaseError, match=r"\[vehicles.spare\] is defined but not used"):
        load_case(overrides={"vehicles.spare.kind": "car23"})


def test_default_time_step_resolves_p2_band_and_excitation():
    case = load_case()
    a = case.analysis
    assert time_step(case) == pytest.approx(1 / (a.steps_per_period * a.resolve_hz))
    v = a.speed_kmh / 3.6
    f = v / 0.5                                       # a 0.5 m wavelength at 300 km/h
    assert time_step(case, f) == pytest.approx(1 / (a.steps_per_period * f))
