"""In-kernel 3-DOF metrics equal the trajectory metrics of helilab.loops.quanser3dof.

The compiled metric part sees every plant step, so each figure of ``compute_metrics``
(errors, saturation, effort, voltages, travel-step responses) must come out the same from
an accumulator as from the full 1 kHz trajectory table.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from helilab.campaign import quanser3dof as cq
from helilab.loops import quanser3dof as q3
from helilab.plants.quanser3dof import ThrustMap
from helilab.scenarios.quanser3dof import fig6_setup, reference_setup
from helilab.sim.batch import simulate_batch


def _compare(setup: q3.Setup) -> dict:
    run = q3.run(setup)
    ref = cq.flatten({k: v for k, v in run.metrics.items()
                      if k not in ("wall_time_s", "realtime_factor")})
    loop, per = cq.stacked_loop([setup])
    x0, xh0, w = cq.initial_states([setup])
    res = simulate_batch(loop, setup.duration, x0, xh0, options=setup.options(),
                         metrics=cq.metric_spec(setup), parallel=False,
                         estimator_state=w if w.shape[1] else None, **per)
    got = res.run_metrics(0)
    extra = got.pop("max_abs_deg")
    flat = cq.flatten(got)
    assert flat.keys() == ref.keys()
    for k, v in ref.items():
        if isinstance(v, float):
            assert flat[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
        else:
            assert flat[k] == v, k
    df = run.trajectory
    for name in ("lambda", "epsilon", "theta"):
        assert extra[name] == pytest.approx(np.degrees(np.max(np.abs(df[name]))), rel=1e-12)
    return run.metrics


def test_reference_benchmark_metrics_through_the_first_travel_step():
    m = _compare(dataclasses.replace(reference_setup(), duration=20.0))
    steps = m["lambda_steps"]
    assert len(steps) == 2 and steps[0]["to_deg"] == pytest.approx(90.0)
    assert steps[0]["overshoot_deg"] > 0 and steps[0]["error_after_deg"] is not None


def test_paper_controller_with_saturation_and_tustin_observer():
    # Tight force limits make the back rotor saturate after the step at 5 s.
    setup = dataclasses.replace(fig6_setup(13), duration=12.0, observer_mode="tustin",
                                f_tilde_limits=(-0.1, 0.6))
    m = _compare(setup)
    assert m["saturation_fraction"]["f2"] > 0  # the saturation counter is exercised


def test_voltage_of_the_metric_part_is_the_thrust_map_inverse():
    th = ThrustMap()
    spec = cq.metric_spec(reference_setup())
    f = np.concatenate([np.linspace(-0.23, 1.0, 2001), [0.0, th(th.v_sp), th(th.v_sn)]])
    got = np.array([cq._voltage(v, spec.params) for v in f])
    np.testing.assert_allclose(got, th.voltage(f), rtol=1e-14, atol=1e-15)


def test_stacked_loop_keeps_the_controller_nominal():
    base = reference_setup()
    setups = [dataclasses.replace(base, plant=base.plant.replace(m3=base.plant.m3 * k))
              for k in (0.9, 1.0, 1.1)]
    _, per = cq.stacked_loop(setups)
    assert set(per) == {"plant_params"}  # the controller, observer, actuator are shared
    setups[1] = dataclasses.replace(setups[1], plant=base.plant.replace(c=1.3))
    _, per = cq.stacked_loop(setups)
    assert set(per) == {"plant_params", "actuator_params"}  # c scales the actuator
    np.testing.assert_allclose(per["actuator_params"][:, -1], [base.plant.c, 1.3, base.plant.c])
