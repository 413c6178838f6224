"""The closed loop of one run: truth, measurements, prediction, detection, planning, speed commands.

Once per planning period (`[predictor] period_s`):

1. every UAV's particle filter has absorbed the GPS fixes up to now (fixes arrive at
   `[sensors] rate_hz`; between them the filter propagates with the simplified model);
2. the predictor propagates copies of all particle sets to the horizon under the speed profiles
   being flown (one batched call);
3. the detector finds the conflict zones and collisions of the predicted trajectories;
4. if a collision is predicted (a new one, or the current plan no longer holds) and avoidance is
   on, the planner replans; otherwise the plan is kept, or tightened on the narrower spreads of
   a nearer encounter (run/improve.py). An "infeasible" answer is planned again
   in the UAVs' whole speed ranges (run/reserve.py), a new "ok" plan is confirmed on the
   prediction made under it (run/confirm.py), an "infeasible" one gets a best effort on narrower
   spreads (run/best_effort.py);
5. the new profiles go to the autopilots (the truth) and to the filters (the prediction).

The truth then flies one period. Everything is recorded to Rerun (optional) and summarised in the
metrics dict of interfaces.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from testbed.config import PlannerConfig, ResolverName, choices
from testbed.errors import InputError
from testbed.run.best_effort import best_effort, narrowed
from testbed.run.confirm import changed_profiles, confirmed
from testbed.run.draft import as_draft
from testbed.run.improve import improved, worth_tightening
from testbed.run.loop_log import LoopLog
from testbed.run.metrics import all_pairs, build_metrics, write_json_atomic
from testbed.run.reserve import in_whole_range
from testbed.run.results import LoopStats, PlanEvent, RunSettings
from testbed.contracts import Trajectory
from testbed.plan.arrival import cut_at_arrival
from testbed.plan.carry import carry_along_plan
from testbed.plan.detect import detect
from testbed.plan.planner import plan
from testbed.plan.qp import QPSolver
from testbed.plan.types import Detection, PlanResult, VehicleState
from testbed.predict.filter import predict_horizon_batch
from testbed.predict.prediction import Prediction
from testbed.profile import SpeedProfile
from testbed.schedule_tracking import PlannedSchedule
from testbed.scenario import Scenario
from testbed.sim.fleet import Fleet
from testbed.run.tracking import FleetTracker
from testbed.run.vehicle_states import vehicle_states

IMMINENT_S = 2.0
"""An infeasible answer marks the run "infeasible" when the collision it could not resolve is
predicted to start within this many seconds after the next planning period: no later plan can
remove it any more. Earlier infeasible answers (a conflict seen at the edge of the horizon, with
the spreads of 30 s ahead) are counted in metrics["infeasible_periods"] and flown with the
planner's fallback; the loop keeps planning as the encounter comes closer and the spreads shrink."""

RESOLVERS = choices(ResolverName)

PARTICLES_LOGGED = 100
"""About how many particles per UAV the recording keeps per period (the stride is logged)."""


@dataclass(frozen=True)
class RunOutcome:
    """Everything one run produced.

    Attributes:
        metrics: the metrics dict of interfaces.md.
        tracks: truth per UAV id ({"t": (T,), "pos": (T, 3), "airspeed": (T,), ...}).
        log: the loop's log (events, timings, required separations, detections at the times a
            new collision was predicted).
    """

    metrics: dict[str, Any]
    tracks: dict[str, dict[str, np.ndarray]]
    log: LoopLog


def _required_separation_m(pred_a, pred_b, scenario: Scenario) -> float:
    """sigma_req of the pair in metres (paper mode: max spreads over the horizon + sigma_safe)."""
    sep = scenario.separation
    return float(pred_a.sigma_max + pred_b.sigma_max + sep.safety_cells * sep.cell_m)


def run(scenario: Scenario, seed: int, **kwargs) -> dict[str, Any]:
    """Fly one scenario closed loop and return (and write) its metrics: see `simulate`."""
    return simulate(scenario, seed, **kwargs).metrics


@dataclass
class _Run:
    """The state of one closed-loop run between planning periods."""

    scenario: Scenario
    fleet: Fleet
    tracker: FleetTracker
    recorder: Any  # a testbed.run.record.Recorder, or None without a recording
    qp_solver: QPSolver  # one per run: its cache warm-starts the replans of this run only
    resolver: ResolverName
    avoidance: bool
    log: LoopLog
    next_plan_s: float = 0.0
    colliding_before: set[tuple[str, str]] = field(default_factory=set)
    observe: Callable[[float, dict[str, Prediction]], None] | None = None


def simulate(scenario: Scenario, seed: int, *, resolver: str | None = None, avoidance: bool = True,
             particles: int | None = None, out_dir: str | Path = "runs", rrd: bool = True,
             stem: str | None = None, progress: Callable[[float], None] | None = None,
             write: bool = True,
             observe: Callable[[float, dict[str, Prediction]], None] | None = None) -> RunOutcome:
    """Fly one scenario closed loop; write its metrics (and recording) and return everything.

    Args:
        scenario: the validated scenario.
        seed: the run's seed; turbulence, sensors and particles all derive from it.
        resolver: "paper" (default: the scenario's), "draft" (the paper's draft as written: speed
            hold, its spread, whole zones; run/draft.py), "fcfs" or "none".
        avoidance: False flies the same truth with the planner off (prediction and detection
            still run and are recorded, so the predicted conflicts can be seen).
        particles: particles per UAV (default: the scenario's).
        out_dir: output folder of DIR/<stem>.json and .rrd.
        rrd: write a Rerun recording.
        stem: output file stem (default <scenario>-s<seed>).
        progress: called with the simulation time (s) once per planning period.
        write: write the metrics JSON.
        observe: called once per planning period with the time (s) and the predictions by UAV
            id, before detection (benchmarks/calibration.py scores them against the truth).

    Returns:
        A RunOutcome; its metrics dict follows interfaces.md, plus "particles",
        "infeasible_periods", "first_collision_predicted_s", "plan_events", "phase_wall_s" and
        "settings". A run that raises anything but InputError or KeyboardInterrupt is returned
        (and written) with status "failed" and the error; what it computed so far is kept.

    Raises:
        InputError: an unknown resolver, a particle count < 1, or bad input found while flying.
    """
    resolver, n_particles = _checked(scenario, resolver, particles)
    given, scenario = scenario, (as_draft(scenario) if resolver == "draft" and avoidance else scenario)
    out = Path(out_dir)
    stem = stem or f"{scenario.name}-s{seed}"
    rrd_path = out / f"{stem}.rrd" if rrd else None
    wall0 = time.perf_counter()
    log = LoopLog()
    state, error = None, None
    try:
        state = _start(scenario, seed, n_particles, resolver, avoidance, log, rrd_path, stem)
        state.observe = observe
        _fly(state, progress)
    except (InputError, KeyboardInterrupt):
        if state is not None and state.recorder is not None:
            state.recorder.flush()  # the periods recorded so far are kept in the file
        raise
    except Exception as exc:  # recorded as a failed run; what was computed so far is kept
        error = f"{type(exc).__name__}: {exc}"
        log.event(state.fleet.t_s if state is not None else 0.0, f"run failed: {error}", "ERROR")
    tracks = {} if state is None else {uid: tr.arrays() for uid, tr in state.fleet.tracks.items()}
    _log_losses(log, tracks, scenario.separation.minimum_m)
    recorded, recording_error = _finish_recording(state, tracks)
    wall = time.perf_counter() - wall0
    settings = RunSettings.of(given, seed, resolver if avoidance else "none", n_particles, rrd)
    metrics = _metrics(scenario, seed, avoidance, state.fleet if state is not None else None, log, tracks, wall,
                       error or recording_error, str(rrd_path) if recorded else None, settings)
    if write:
        write_json_atomic(out / f"{stem}.json", metrics)
    return RunOutcome(metrics, tracks, log)


def _checked(scenario: Scenario, resolver: str | None, particles: int | None) -> tuple[ResolverName, int]:
    """The resolver and the particle count of a run (the scenario's unless given), or InputError."""
    name = resolver or scenario.planner.resolver
    if name not in RESOLVERS:  # before anything runs
        raise InputError(f"expected one of {', '.join(RESOLVERS)}, got {name!r}", key="resolver")
    n_particles = scenario.predictor.particles if particles is None else int(particles)
    if n_particles < 1:
        raise InputError(f"expected a particle count > 0, got {n_particles}", key="particles")
    return name, n_particles


def _start(scenario: Scenario, seed: int, n_particles: int, resolver: ResolverName, avoidance: bool,
           log: LoopLog, rrd_path: Path | None, stem: str) -> _Run:
    """The truth, the filters, the recording (if `rrd_path`) and the QP solver of a new run."""
    fleet = Fleet(scenario, seed)
    tracker = FleetTracker(scenario, fleet, seed, n_particles)
    recorder = None
    if rrd_path is not None:
        from testbed.run.record import Recorder

        recorder = Recorder(rrd_path, scenario, recording_id=stem)
    return _Run(scenario, fleet, tracker, recorder, QPSolver(), resolver, avoidance, log)


def _fly(state: _Run, progress: Callable[[float], None] | None) -> None:
    """Step the truth to the end of the scenario (or of every flight), planning once per period."""
    scenario, fleet, log = state.scenario, state.fleet, state.log
    while fleet.t_s < scenario.duration_s - 1e-9 and not fleet.finished:
        t = fleet.t_s
        c_filter = time.perf_counter()
        state.tracker.measure()
        log.phase_s["filter"] += time.perf_counter() - c_filter
        if t >= state.next_plan_s - 1e-9:
            _planning_period(state, t)
            state.next_plan_s += scenario.predictor.period_s
            if progress is not None:
                progress(t)
        c0 = time.perf_counter()
        fleet.step()
        log.phase_s["truth"] += time.perf_counter() - c0


def _planning_period(state: _Run, t: float) -> None:
    """Steps 2-5 of the module docstring at time t (s), for the UAVs that have a filter."""
    scenario, log, sep = state.scenario, state.log, state.scenario.separation
    tracked = state.tracker.tracked()
    if not tracked:
        return
    state.tracker.catch_up(tracked)
    by_id = _predict(state, tracked)
    if state.observe is not None:
        state.observe(t, by_id)
    trajectories = _trajectories(state, by_id)
    detection = _detect(state, t, trajectories)
    result = None
    if state.avoidance and detection.has_collision:
        result = _replan(state, by_id, trajectories, detection, tracked, t)
    elif state.avoidance:
        result = _tighten(state, by_id, detection, tracked, t)
    for i, a in enumerate(tracked):
        for b in tracked[i + 1:]:
            key = tuple(sorted((a, b)))
            log.required_sep_m.setdefault(key, []).append(
                (t, _required_separation_m(by_id[a], by_id[b], scenario)))
    if state.recorder is not None:
        c0 = time.perf_counter()
        state.recorder.period(t, by_id, detection, sep.cell_m, result)
        log.phase_s["recording"] += time.perf_counter() - c0


def _predict(state: _Run, tracked: list[str],
             what_if: tuple[dict[str, SpeedProfile], dict[str, PlannedSchedule | None]] | None = None) -> dict:
    """One batched prediction of the tracked UAVs to the horizon, by UAV id.

    what_if: (profiles, schedules) by UAV id to predict under instead of the ones being flown,
    with the tracker's what-if Generators, so that the filters' own streams are left as they are
    (run/confirm.py); such predictions are not counted in `predictor_ms`.
    """
    fleet, filters, log, pr, tracker = (state.fleet, state.tracker.filters, state.log,
                                        state.scenario.predictor, state.tracker)
    c0 = time.perf_counter()
    profiles, schedules, rngs = [fleet.profiles[i] for i in tracked], None, None
    if what_if is not None:
        profiles = [what_if[0][i] for i in tracked]
        schedules = [what_if[1][i] for i in tracked]
        rngs = [tracker.what_if_rngs[i] for i in tracked]
    preds = predict_horizon_batch([filters[i] for i in tracked], pr.horizon_s, pr.sample_s, profiles,
                                  n_keep=PARTICLES_LOGGED, cache=tracker.propagators,
                                  schedules=schedules, rngs=rngs)
    if what_if is None:
        log.predictor_ms.append((time.perf_counter() - c0) * 1e3)
    log.phase_s["prediction"] += time.perf_counter() - c0
    return dict(zip(tracked, preds))


def _detect(state: _Run, t: float, trajectories: list[Trajectory]) -> Detection:
    """Conflict zones and collisions of the predictions; logs each newly predicted collision."""
    log = state.log
    detection = _detection(state, trajectories)
    pairs_now = {(c.a, c.b) for c in detection.collisions}
    for a, b in sorted(pairs_now - state.colliding_before):
        log.event(t, f"collision predicted {a}-{b}", "WARN")
        if log.first_collision_s is None:
            log.first_collision_s = t
    if pairs_now - state.colliding_before:
        log.zone_snapshots.append((t, detection))
    state.colliding_before = pairs_now
    return detection


def _trajectories(state: _Run, by_id: dict, profiles: dict[str, SpeedProfile] | None = None
                  ) -> list[Trajectory]:
    """The detector's inputs: each prediction as a Trajectory, carried past the horizon along
    the profile it was made for (`profiles`, by UAV id; default the ones being flown), and ended
    where the UAV arrives (plan/arrival.py)."""
    scenario, sep = state.scenario, state.scenario.separation
    profiles = profiles or state.fleet.profiles
    out = []
    for uid, p in by_id.items():
        u = scenario.uav(uid)
        traj = p.to_trajectory(uid, u.min_speed_mps, u.max_speed_mps, u.cooperative, sep.spread)
        out.append(cut_at_arrival(_carried(state, uid, traj, profiles[uid]), u.path_length_m))
    return out


def _detection(state: _Run, trajectories: list[Trajectory], scale: float = 1.0,
               margin_s: float | None = None) -> Detection:
    """The detector's answer on `trajectories` (`_trajectories`), their spreads scaled by `scale`
    (best_effort.narrowed; 1: as predicted), with the time margin `margin_s` (s; None: the
    scenario's `planner.margin_s`)."""
    scenario, sep = state.scenario, state.scenario.separation
    margin_s = scenario.planner.margin_s if margin_s is None else margin_s
    if scale != 1.0:
        trajectories = [narrowed(tr, scale) for tr in trajectories]
    c0 = time.perf_counter()
    detection = detect(trajectories, sep.cell_m, sep.safety_cells, sep.spread,
                       time_margin_s=margin_s, boxes=sep.boxes)
    state.log.phase_s["detection"] += time.perf_counter() - c0
    return detection


def _carried(state: _Run, uid: str, traj: Trajectory, profile: SpeedProfile) -> Trajectory:
    """The trajectory carried `[separation] carry_s` past the horizon along UAV uid's `profile`
    (plan/carry.py), with the mean wind along its current leg."""
    carry_s = state.scenario.separation.carry_s
    if not carry_s > 0:
        return traj
    fleet = state.fleet
    geom = fleet.geoms[uid]
    leg = min(fleet.leg_of(uid), geom.n_legs - 1)
    wind = float(np.asarray(state.scenario.environment.wind_mps[:2], dtype=float) @ geom.unit_h[leg])
    return carry_along_plan(traj, geom.point_at, geom.length_m, profile.speed_at, wind, carry_s,
                            state.scenario.predictor.sample_s)


def _log_losses(log: LoopLog, tracks: dict[str, dict[str, np.ndarray]], minimum_m: float) -> None:
    """One ERROR event per pair that lost separation, at its closest approach."""
    for p in all_pairs(tracks):
        if p.los_events(minimum_m):
            log.event(p.at_s, f"loss of separation {p.a}-{p.b}: {p.min_m:.1f} m < {minimum_m:g} m", "ERROR")


def _finish_recording(state: _Run | None, tracks: dict[str, dict[str, np.ndarray]]) -> tuple[bool, str | None]:
    """The recording's end of run: truth tracks, separations, the event log; then close it.

    Returns:
        (whether a complete recording was written, the error that stopped it or None).
    """
    if state is None or state.recorder is None:
        return False, None
    recorder, log = state.recorder, state.log
    c0 = time.perf_counter()
    try:
        recorder.truth_tracks(tracks)
        recorder.separation(tracks, log.required_sep_m, state.scenario.separation.minimum_m)
        for t_ev, text, level in sorted(log.events, key=lambda e: e[0]):
            recorder.event(t_ev, text, level)
        recorder.close()
    except Exception as exc:  # the run's metrics are still written, the run marked failed
        return False, f"recording failed: {type(exc).__name__}: {exc}"
    finally:
        log.phase_s["recording"] += time.perf_counter() - c0
    return True, None


def _metrics(scenario: Scenario, seed: int, avoidance: bool, fleet: Fleet | None, log: LoopLog,
             tracks: dict[str, dict[str, np.ndarray]], wall_s: float, error: str | None, rrd: str | None,
             settings: RunSettings) -> dict[str, Any]:
    """The metrics dict of the run (interfaces.md) from the loop's log and the truth (`fleet`
    None: the run failed before its truth was built)."""
    loop = LoopStats(infeasible_periods=log.infeasible_periods, best_effort_periods=log.best_effort_periods,
                     confirm_replans=log.confirm_replans, reserve_periods=log.reserve_periods,
                     tightened_periods=log.tightened_periods, tightening_calls=log.tightening_calls,
                     first_collision_predicted_s=log.first_collision_s,
                     plan_events=tuple(PlanEvent(round(t, 3), s) for t, s in log.plan_statuses),
                     phase_wall_s=tuple((k, round(v, 4)) for k, v in log.phase_s.items()))
    return build_metrics(
        scenario=scenario, seed=seed, resolver=settings.resolver, avoidance=avoidance, tracks=tracks,
        arrival_s=fleet.arrival_s if fleet is not None else {}, sim_time_s=fleet.t_s if fleet is not None else 0.0,
        wall_time_s=wall_s, error=error, infeasible=log.infeasible, planner_calls=log.planner_calls,
        planner_budget_reached=log.planner_budget_reached, replans=log.replans, planner_ms=log.planner_ms, predictor_ms=log.predictor_ms, rrd=rrd,
        particles=settings.particles, loop=loop, settings=settings).to_dict()


def _planning_inputs(state: _Run, by_id: dict, tracked: list[str]
                     ) -> tuple[PlannerConfig, dict[str, VehicleState], dict[str, SpeedProfile]]:
    """The planner's settings with the run's resolver, the tracked UAVs' states (inside the
    planning band) and the cooperative ones' profiles being flown, by id."""
    scenario, fleet = state.scenario, state.fleet
    current = {uid: fleet.profiles[uid] for uid in tracked if scenario.uav(uid).cooperative}
    return (replace(scenario.planner, resolver=state.resolver),
            vehicle_states(scenario, fleet, state.tracker.filters, by_id, tracked), current)


def _replan(state: _Run, by_id: dict, trajectories: list[Trajectory], detection: Detection, tracked: list[str],
            t: float) -> PlanResult:
    """Call the planner (and after an "infeasible" answer its best effort, run/best_effort.py)
    and apply its profiles to the truth and to the filters."""
    scenario, fleet, log, filters = state.scenario, state.fleet, state.log, state.tracker.filters
    config, states, current = _planning_inputs(state, by_id, tracked)
    elapsed = log.planning_clock()
    result = plan(detection, states, t, config, current=current, qp_solver=state.qp_solver)
    soonest = min((c.t_start for c in detection.collisions), default=float("inf"))
    imminent = soonest - t <= scenario.predictor.period_s + IMMINENT_S
    if config.whole_range and imminent:
        band = result
        result, states = in_whole_range(result, states, lambda: vehicle_states(scenario, fleet, filters, by_id, tracked, True),
                                        lambda st: plan(detection, st, t, config, current=current, qp_solver=state.qp_solver))
        log.reserve_periods += result is not band
    if result.status == "ok" and config.confirm:
        first = result
        result = confirmed(first, current, lambda flown: _plan_on_own_prediction(state, flown, states, tracked, t,
                                                                                   config))
        log.confirm_replans += result is not first
    if result.status == "infeasible" and config.best_effort:
        flown = best_effort(result, detection,
                            lambda scale, margin: _detection(state, trajectories, scale, margin),
                            states, t, config, current, state.qp_solver)
        log.best_effort_periods += flown is not result
        result = flown
    planning_s = elapsed()
    log.planner_ms.append(planning_s * 1e3)
    log.phase_s["planning"] += planning_s
    log.planner_calls += 1
    log.plan_statuses.append((t, result.status))
    if result.budget_phase is not None:
        log.planner_budget_reached += 1
        if log.planner_budget_reached == 1:
            log.event(t, f"planner: time budget reached ({result.budget_phase}): {result.message}", "WARN")
    if result.status == "infeasible":
        log.infeasible_periods += 1
        if imminent and not log.infeasible:
            log.event(t, f"planner: no solution for the collision predicted at {soonest:.1f} s: "
                         f"{result.message}", "ERROR")
            log.infeasible = True
        elif log.infeasible_periods == 1:
            log.event(t, f"planner: no solution yet (collision predicted at {soonest:.1f} s, flying the "
                         f"fallback): {result.message}", "WARN")
    if result.status in ("ok", "infeasible"):
        _fly_profiles(state, result, states, t)
    return result


def _fly_profiles(state: _Run, result: PlanResult, states: dict[str, VehicleState], t: float) -> None:
    """Send the answer's new profiles to the autopilots (the truth) and to the filters."""
    fleet, log = state.fleet, state.log
    changed = list(changed_profiles(result, fleet.profiles))
    if not changed:
        return
    log.replans += 1
    orders = "; ".join(f"zone {z}: {' > '.join(o)}" for z, o in sorted(result.orders.items()))
    log.event(t, f"plan {result.status} ({state.resolver}): new profiles for {', '.join(changed)}"
                 + (f"; orders {orders}" if orders else ""))
    for uid in changed:
        fleet.set_profile(uid, result.profiles[uid], t, states[uid].s_m)
        log.profile_changes.append((t, uid))
        state.tracker.filters[uid].set_profile(result.profiles[uid], fleet.schedules[uid])


def _tighten(state: _Run, by_id: dict, detection: Detection, tracked: list[str], t: float) -> PlanResult | None:
    """In a period without a collision, fly a confirmed plan that costs clearly less than the one
    being flown (run/improve.py); None when the flown plan stays."""
    log = state.log
    config, states, current = _planning_inputs(state, by_id, tracked)
    if not worth_tightening(config, detection, states, current):
        return None
    elapsed = log.planning_clock()
    result = improved(detection, states, t, config, current, state.qp_solver,
                      lambda flown: _plan_on_own_prediction(state, flown, states, tracked, t, config))
    log.phase_s["planning"] += elapsed()
    log.tightening_calls += 1
    if result is not None:
        log.tightened_periods += 1
        _fly_profiles(state, result, states, t)
    return result


def _plan_on_own_prediction(state: _Run, flown: dict[str, SpeedProfile], states: dict[str, VehicleState],
                            tracked: list[str], t: float, config: PlannerConfig) -> PlanResult:
    """The planner's answer on the prediction of the tracked UAVs under `flown` (the new plan's
    profiles of the cooperative UAVs, by id; run/confirm.py), with that plan as the one being
    flown. A changed profile's schedule is issued now, as `Fleet.set_profile` will issue it."""
    fleet = state.fleet
    profiles = {uid: flown.get(uid, fleet.profiles[uid]) for uid in tracked}
    schedules = {uid: (fleet.schedule_for(uid, p, t, states[uid].s_m)
                       if not p.same_as(fleet.profiles[uid]) else fleet.schedules.get(uid))
                 for uid, p in profiles.items()}
    by_id = _predict(state, tracked, (profiles, schedules))
    detection = _detection(state, _trajectories(state, by_id, profiles))
    return plan(detection, states, t, config, current=flown, qp_solver=state.qp_solver)
