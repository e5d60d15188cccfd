"""The robot in the loop (promp_predictor.core.assist, online.commitment) on scripted inputs whose
answers are known in closed form: the arm's rest-to-rest time and limits, a straight-line hand
with scripted commitments (the handover, wait, idle, lead, wrong and safety times), the rules on
scripted probabilities, the scores of hand-made results, the tuning on tiny traces where one
candidate is best, the online commitment's messages; and the pictures (core.assist.plots).

The simulated hands are sampled at 1 kHz, where the arm's discretisation error is about a step
(the tolerances are 2-3 steps); the arm's own tests also run at 100 Hz, the models' rate. The
tests whose message starts with BUG expose bugs of the code under test (see each message)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from promp_predictor.constants import NS
from promp_predictor.core.assist.plots import lead_vs_wrong, timeline
from promp_predictor.core.assist.robot import PointArm, RobotSpec, Scene, travel_time
from promp_predictor.core.assist.rules import (
    COMMIT,
    RETRACT,
    Commitment,
    Event,
    ExpectedGainRule,
    LabelRule,
    ThresholdRule,
    describe,
    rule_from,
)
from promp_predictor.core.assist.scores import REACTIVE, compared, summarise
from promp_predictor.core.assist.simulation import ReachResult, arrival_index, simulate_reach
from promp_predictor.core.assist.traces import Trace, events_of
from promp_predictor.core.assist.tuning import MAX_WRONG_PER_100, candidates, tune
from promp_predictor.core.methods import Prediction
from promp_predictor.core.silence import RETURN
from promp_predictor.online.commitment import OnlineCommitment, decode, encode

SPEC = RobotSpec()
V, A = SPEC.max_speed, SPEC.max_accel
X = np.array([1.0, 0.0, 0.0])

# The hand: a straight line from START at HAND_SPEED to STOP, then still for STILL_S.
START, STOP = np.array([-0.45, 0.0, 0.0]), np.zeros(3)
HAND_SPEED, STILL_S = 0.3, 0.4
REACH_S = 0.45 / HAND_SPEED  # 1.5 s: the hand is at STOP from then on
FAST = 1000.0  # Hz: the simulations' rate

# FAR: the arm's path (home to either target) stays >= 0.5 m from the hand: no slow-down.
FAR = Scene(("near", "side"), np.array([[0.5, 0.0, 0.0], [0.5, 0.3, 0.0]]),
            np.array([1.0, 0.15, 0.0]), START)
# AT_HAND: target 0 is where the hand stops; the arm comes to it from 1 m away along x.
AT_HAND = Scene(("here", "there"), np.array([[0.0, 0.0, 0.0], [0.0, 0.3, 0.0]]),
                np.array([1.0, 0.0, 0.0]), START)


def straight_hand(rate: float, start: np.ndarray = START, stop: np.ndarray = STOP,
                  speed: float = HAND_SPEED, still_s: float = STILL_S) -> np.ndarray:
    """(n, 3) at ``rate``: from ``start`` towards ``stop`` at ``speed``, then still."""
    length = float(np.linalg.norm(stop - start))
    t = np.arange(round((length / speed + still_s) * rate) + 1) / rate
    return start + np.minimum(speed * t, length)[:, None] * (stop - start) / length


def known_arrival(rate: float, length: float = 0.45, speed: float = HAND_SPEED,
                  radius: float = SPEC.arrival_radius) -> float:
    """The first sample's time from which the straight hand stays within ``radius`` of its stop."""
    return math.ceil((length - radius) / speed * rate) / rate


def run_arm(start: np.ndarray, goal: np.ndarray | None, rate: float, spec: RobotSpec = SPEC,
            hand: np.ndarray | None = None, steps: int = 100_000,
            velocity: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (incl. the start) of an arm stepped until at rest at ``goal``
    (or at rest, for None), at most ``steps`` steps."""
    arm = PointArm(start, spec)
    if velocity is not None:
        arm.velocity = np.asarray(velocity, float).copy()
    xs, vs = [arm.position.copy()], [arm.velocity.copy()]
    for _ in range(steps):
        arm.step(1.0 / rate, goal, hand)
        xs.append(arm.position.copy())
        vs.append(arm.velocity.copy())
        done = arm.speed == 0.0 and (goal is None or np.array_equal(arm.position, goal))
        if done:
            break
    return np.array(xs), np.array(vs)


# --- the arm --------------------------------------------------------------------------------


def test_travel_time_is_the_closed_form():
    """Triangle below v²/a, trapezoid above, continuous at v²/a."""
    assert travel_time(0.1, SPEC) == pytest.approx(2.0 * math.sqrt(0.1 / A))
    assert travel_time(1.0, SPEC) == pytest.approx(1.0 / V + V / A)
    assert travel_time(V * V / A, SPEC) == pytest.approx(2.0 * V / A)
    assert travel_time(V * V / A * (1 + 1e-9), SPEC) == pytest.approx(2.0 * V / A)
    assert travel_time(0.0, SPEC) == 0.0
    slow = dataclasses.replace(SPEC, max_speed=0.25)
    assert travel_time(0.1, slow) == pytest.approx(0.1 / 0.25 + 0.25 / A)


@pytest.mark.parametrize("rate", [100.0, 1000.0])
@pytest.mark.parametrize("distance", [0.05, 0.2, 0.522, 1.0])
def test_a_rest_to_rest_move_takes_the_closed_form_time(rate, distance):
    """The arm stepped at ``rate`` arrives at rest within one step of ``travel_time``."""
    goal = distance * X
    xs, _ = run_arm(np.zeros(3), goal, rate)
    took = (len(xs) - 1) / rate
    assert np.array_equal(xs[-1], goal)
    assert abs(took - travel_time(distance, SPEC)) <= 1.0 / rate + 1e-9, (
        f"BUG robot.PointArm: a {distance} m move at {rate:g} Hz took {took:.3f} s, the closed "
        f"form {travel_time(distance, SPEC):.4f} s (more than a step off: it overshoots)")


@pytest.mark.parametrize("rate", [100.0, 1000.0])
@pytest.mark.parametrize("distance", [0.05, 0.522, 1.0])
def test_the_arm_never_passes_its_goal(rate, distance):
    """Braking for the goal stops at it: never beyond it by more than the tolerance."""
    xs, _ = run_arm(np.zeros(3), distance * X, rate)
    overshoot = float(xs[:, 0].max() - distance)
    assert overshoot <= SPEC.tolerance, (
        f"BUG robot.PointArm: at {rate:g} Hz it passes the goal by {1000 * overshoot:.1f} mm "
        f"and comes back (braking from sqrt(2 a d) of the distance before the step)")


@pytest.mark.parametrize("rate", [100.0, 1000.0])
def test_the_arm_keeps_its_speed_and_acceleration_limits(rate):
    """Speed <= max_speed and, by finite differences of the positions, acceleration <=
    max_accel, on a long move with a turn (a new goal half way)."""
    dt = 1.0 / rate
    xs1, vs1 = run_arm(np.zeros(3), np.array([1.0, 0.0, 0.0]), rate, steps=int(0.3 * rate))
    arm = PointArm(xs1[-1], SPEC)
    arm.velocity = vs1[-1].copy()
    xs, vs = list(xs1), list(vs1)
    goal = np.array([0.6, 0.8, 0.2])
    while not (arm.speed == 0.0 and np.array_equal(arm.position, goal)):
        arm.step(dt, goal, None)
        xs.append(arm.position.copy())
        vs.append(arm.velocity.copy())
        assert len(xs) < 100 * rate
    xs, vs = np.array(xs), np.array(vs)
    assert np.linalg.norm(vs, axis=1).max() <= V * (1 + 1e-9)
    assert np.linalg.norm(np.diff(vs, axis=0), axis=1).max() / dt <= A * (1 + 1e-9)
    fd_speed = np.linalg.norm(np.diff(xs, axis=0), axis=1) / dt
    assert fd_speed.max() <= V * (1 + 1e-9)
    fd_accel = np.linalg.norm(np.diff(xs, 2, axis=0), axis=1) / dt ** 2
    worst = int(np.argmax(fd_accel))
    assert fd_accel[worst] <= A * (1 + 1e-6), (
        f"BUG robot.PointArm: at {rate:g} Hz the positions accelerate at {fd_accel[worst]:.1f} "
        f"m/s² (step {worst} of {len(xs)}): the final snap to the goal (within tolerance) and "
        f"the overshoot before it")


@settings(max_examples=40, deadline=None)
@given(st.floats(0.01, 1.2), st.floats(-math.pi, math.pi), st.sampled_from([100.0, 1000.0]))
def test_any_move_keeps_the_state_limits_and_ends_at_rest_at_the_goal(distance, angle, rate):
    """Property: the velocity the arm keeps never exceeds max_speed, changes by at most
    max_accel per s, and the arm ends at rest exactly at the goal."""
    goal = distance * np.array([math.cos(angle), math.sin(angle), 0.3])
    xs, vs = run_arm(np.array([0.1, -0.2, 0.0]), goal, rate, steps=int(5 * rate))
    assert np.array_equal(xs[-1], goal)
    assert np.linalg.norm(vs[-1]) == 0.0
    assert np.linalg.norm(vs, axis=1).max() <= V * (1 + 1e-9)
    assert np.linalg.norm(np.diff(vs, axis=0), axis=1).max() * rate <= A * (1 + 1e-9)


@pytest.mark.parametrize("rate", [100.0, 1000.0])
def test_within_the_safety_distance_of_a_still_hand_the_arm_is_slow(rate):
    """Starting 0.1 m from the goal with the hand at the goal: never above reduced_speed, and
    the move takes the closed form at reduced_speed. Starting 1 m away: once it has been inside
    the safety distance long enough to brake, never above reduced_speed."""
    hand = np.zeros(3)
    xs, vs = run_arm(0.1 * X, np.zeros(3), rate, hand=hand)
    assert np.linalg.norm(vs, axis=1).max() <= SPEC.reduced_speed * (1 + 1e-9)
    slow = dataclasses.replace(SPEC, max_speed=SPEC.reduced_speed)
    assert abs((len(xs) - 1) / rate - travel_time(0.1, slow)) <= 2.0 / rate

    xs, vs = run_arm(X, np.zeros(3), rate, hand=hand)
    inside = np.flatnonzero(np.linalg.norm(xs - hand, axis=1) < SPEC.safety_distance)
    brake = (V - SPEC.reduced_speed) / A
    settled = inside[0] + math.ceil(brake * rate) + 1
    assert np.linalg.norm(vs[settled:], axis=1).max() <= SPEC.reduced_speed * (1 + 1e-9)
    assert np.linalg.norm(vs[inside[0]]) > SPEC.reduced_speed  # it came in fast


@pytest.mark.parametrize("rate", [100.0, 1000.0])
def test_no_goal_decelerates_to_rest_at_max_accel(rate):
    """At full speed, goal None: the speed falls by max_accel*dt a step to exactly 0, in the
    closed-form time and distance, and the arm then stays where it is."""
    dt = 1.0 / rate
    xs, vs = run_arm(np.zeros(3), None, rate, velocity=V * X)
    speeds = np.linalg.norm(vs, axis=1)
    assert speeds[-1] == 0.0
    assert np.all(np.diff(speeds) <= 0)
    assert np.allclose(-np.diff(speeds)[:-1], A * dt)
    assert len(speeds) - 1 == math.ceil(V / (A * dt) - 1e-9)
    assert xs[-1, 0] == pytest.approx(V * V / (2 * A), abs=V * dt)
    arm = PointArm(xs[-1], SPEC)
    arm.step(dt, None, None)
    assert np.array_equal(arm.position, xs[-1]) and arm.speed == 0.0


# --- the reach ------------------------------------------------------------------------------


def test_arrival_index_on_known_profiles():
    hand = straight_hand(100.0)  # 3 mm a sample to 1.5 s; within 2 cm of the stop from 144 on
    assert arrival_index(hand, 0.02) == 144
    assert arrival_index(straight_hand(FAST), 0.02) == round(known_arrival(FAST) * FAST)
    assert arrival_index(np.zeros((7, 3)), 0.02) == 0  # still throughout
    # near the stop at sample 20, away again, back to stay from sample 60: the last approach
    x = np.concatenate([np.linspace(0, 1, 21), np.linspace(1, 0.5, 20), np.linspace(0.5, 1, 20),
                        np.ones(10)])
    wiggle = x[:, None] * X
    assert arrival_index(wiggle, 0.02) == 60
    moving = np.arange(10)[:, None] * 0.01 * X  # never stops: the last sample only
    assert arrival_index(moving, 0.005) == 9


def reach(events=(), scene: Scene = FAR, rate: float = FAST, **kw) -> ReachResult:
    return simulate_reach(straight_hand(rate), rate, list(events), scene, SPEC, **kw)


def distance(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)))


ARRIVAL = known_arrival(FAST)  # 1.434 s
T_HOME = travel_time(distance(FAR.home, FAR.targets[0]), SPEC)  # 0.438 s
DT = 1.0 / FAST


def test_the_reactive_robot_starts_once_it_knows_where_the_hand_stopped():
    r = reach()
    start = ARRIVAL + SPEC.stop_detect
    assert r.target == 0
    assert r.arrival == pytest.approx(ARRIVAL)
    assert r.handover == pytest.approx(start + T_HOME, abs=2 * DT)
    assert r.wait == pytest.approx(r.handover - r.arrival)
    assert r.idle == pytest.approx(start, abs=DT)  # still until it knew, then moving
    assert (r.lead, r.commitments, r.wrong, r.safety) == (0.0, 0, 0, 0.0)
    assert len(r.robot) == round(r.handover * FAST) + 1
    assert np.array_equal(r.robot[0], FAR.home) and np.array_equal(r.robot[-1], FAR.targets[0])
    still = round(start * FAST)
    assert np.all(r.robot[:still] == FAR.home) and not np.array_equal(r.robot[still + 1],
                                                                      FAR.home)


def test_an_early_correct_commitment_hands_over_at_the_arrival():
    t_c = 0.3
    r = reach([Event(COMMIT, t_c, 0, 0.9)])
    assert r.handover == pytest.approx(ARRIVAL, abs=DT)
    assert r.wait == pytest.approx(0.0, abs=DT)
    assert r.lead == pytest.approx(ARRIVAL - t_c)
    assert (r.commitments, r.wrong, r.safety) == (1, 0, 0.0)
    # still until the commitment + latency, moving T_HOME, still at the target until the hand
    moving_until = t_c + SPEC.latency + T_HOME
    assert r.idle == pytest.approx((t_c + SPEC.latency) + (ARRIVAL - moving_until), abs=2 * DT)
    assert np.all(r.robot[:round((t_c + SPEC.latency) * FAST)] == FAR.home)  # the latency


def test_a_late_correct_commitment_makes_the_person_wait_the_rest_of_the_travel():
    t_c = ARRIVAL - 0.1
    r = reach([Event(COMMIT, t_c, 0, 0.9)])
    assert r.handover == pytest.approx(t_c + SPEC.latency + T_HOME, abs=2 * DT)
    assert r.wait == pytest.approx(r.handover - ARRIVAL)
    assert r.lead == pytest.approx(0.1)
    assert r.idle == pytest.approx(t_c + SPEC.latency, abs=DT)
    assert reach().handover - r.handover == pytest.approx(
        SPEC.stop_detect + 0.1 - SPEC.latency, abs=2 * DT)


def test_a_wrong_commitment_is_counted_and_costs_the_way_back():
    right, wrong = reach([Event(COMMIT, 0.3, 0, 0.9)]), reach([Event(COMMIT, 0.3, 1, 0.9)])
    side = travel_time(distance(FAR.targets[0], FAR.targets[1]), SPEC)
    assert (wrong.commitments, wrong.wrong, wrong.lead) == (1, 1, 0.0)
    assert wrong.handover == pytest.approx(ARRIVAL + SPEC.stop_detect + side, abs=2 * DT)
    assert wrong.handover > right.handover + 0.3
    assert wrong.handover < reach().handover  # from the side target it is nearer than home
    assert wrong.target == 0


def test_a_retraction_counts_as_wrong_and_stops_the_arm():
    t_c, t_r = 0.3, 0.35
    r = reach([Event(COMMIT, t_c, 0, 0.9), Event(RETRACT, t_r, 0, 0.3)])
    assert (r.commitments, r.wrong, r.lead) == (1, 1, 0.0)
    stopped = round((t_r + SPEC.latency + V / A) * FAST) + 1  # braked within V/A at most
    knows = round((ARRIVAL + SPEC.stop_detect) * FAST)
    assert np.all(r.robot[stopped:knows] == r.robot[stopped])  # stood still until it knew
    assert not np.array_equal(r.robot[stopped], FAR.home)  # part of the way
    assert reach([Event(COMMIT, t_c, 0, 0.9)]).handover < r.handover < reach().handover
    again = reach([Event(COMMIT, t_c, 0, 0.9), Event(RETRACT, t_r, 0, 0.3),
                   Event(COMMIT, 0.5, 0, 0.8)])
    assert (again.commitments, again.wrong) == (2, 1)
    assert again.lead == pytest.approx(ARRIVAL - 0.5)
    assert again.handover == pytest.approx(ARRIVAL, abs=DT)


def test_events_in_any_order_score_as_in_time_order():
    """simulate_reach sorts the events for the arm; the scores must read them in time order
    too (messages may come in any order)."""
    events = [Event(COMMIT, 0.3, 1, 0.9), Event(RETRACT, 0.4, 1, 0.2), Event(COMMIT, 0.5, 0, 0.9)]
    ordered = reach(events)
    assert (ordered.commitments, ordered.wrong, ordered.lead) == (2, 1, pytest.approx(
        ARRIVAL - 0.5))
    shuffled = reach([events[2], events[1], events[0]])
    assert (shuffled.wrong, shuffled.lead) == (ordered.wrong, ordered.lead), (
        f"BUG simulation.count_commitments: events out of time order score wrong "
        f"{shuffled.wrong}, lead {shuffled.lead:.2f} against {ordered.wrong}, "
        f"{ordered.lead:.2f} in order (it takes the last one listed as the standing one)")
    assert shuffled.handover == ordered.handover


def test_events_after_the_arrival_are_not_scored():
    """A commitment after the arrival neither counts nor leads (count_commitments)."""
    r = reach([Event(COMMIT, ARRIVAL + 0.01, 0, 0.9)])
    assert (r.commitments, r.wrong, r.lead) == (0, 0, 0.0)


def safe_reactive_time(length: float, spec: RobotSpec = SPEC) -> tuple[float, float]:
    """(travel, time inside the safety distance) of a rest-to-rest move of ``length`` towards a
    still hand at the goal (``length`` - safety_distance >= v²/2a, and the braking for the goal
    starts inside): full speed to the zone, braking to the reduced speed, on at it, braking."""
    v, a, r, s = spec.max_speed, spec.max_accel, spec.reduced_speed, spec.safety_distance
    outside = (length - s) / v + v / (2 * a)
    rest = s - (v * v - r * r) / (2 * a)
    inside = (v - r) / a + rest / r + r / (2 * a)
    return outside + inside, inside


def test_the_safety_time_counts_the_moving_arm_near_the_hand_only():
    far = reach()
    assert far.safety == 0.0
    # reactive, the hand at the target: the arm comes in and slows down
    r = reach(scene=AT_HAND)
    travel, inside = safe_reactive_time(1.0)
    start = ARRIVAL + SPEC.stop_detect
    assert r.handover == pytest.approx(start + travel, abs=3 * DT), (
        f"BUG robot.PointArm (its braking, as test_the_arm_never_passes_its_goal): the slowed "
        f"move took {r.handover - start:.4f} s, the closed form {travel:.4f} s")
    assert r.safety == pytest.approx(inside, abs=3 * DT)
    assert r.handover > start + travel_time(1.0, SPEC) + 0.1  # slower than unhindered
    # early: the arm waits at the target (still) while the hand arrives: no safety time
    early = reach([Event(COMMIT, 0.1, 0, 0.9)], scene=AT_HAND)
    hand = straight_hand(FAST)
    assert distance(hand[round(0.1 * FAST + (SPEC.latency + travel_time(1.0, SPEC)) * FAST)],
                    AT_HAND.targets[0]) > SPEC.safety_distance
    assert early.safety == 0.0 and early.handover == pytest.approx(ARRIVAL, abs=DT)


def test_a_hand_near_the_feeder_slows_the_whole_move_and_only_the_move_counts():
    """The hand still 7 cm from the feeder and the target: every moving step is safety time,
    none of the steps before (the arm still while it does not know)."""
    scene = Scene(("only",), np.array([[0.1, 0.0, 0.0]]), np.zeros(3), np.array([0.05, 0.5, 0]))
    hand = np.tile([0.05, 0.05, 0.0], (100, 1))
    r = simulate_reach(hand, FAST, [], scene, SPEC)
    slow = travel_time(0.1, dataclasses.replace(SPEC, max_speed=SPEC.reduced_speed))
    assert r.arrival == 0.0
    assert r.idle == pytest.approx(SPEC.stop_detect, abs=DT)
    assert r.safety == pytest.approx(slow, abs=2 * DT)
    assert r.handover == pytest.approx(SPEC.stop_detect + slow, abs=2 * DT)
    assert r.safety + r.idle == pytest.approx(r.handover, abs=1e-9)


def test_the_given_target_overrides_the_nearest():
    r = reach(target=1)
    assert r.target == 1
    side = travel_time(distance(FAR.home, FAR.targets[1]), SPEC)
    assert r.handover == pytest.approx(ARRIVAL + SPEC.stop_detect + side, abs=2 * DT)
    assert reach([Event(COMMIT, 0.3, 0, 0.9)], target=1).wrong == 1


# --- the rules ------------------------------------------------------------------------------

STEP = 0.05


def feed(rule, probas, known=None, remaining=None, labels=None) -> list[Event]:
    """The events of ``rule`` over predictions every STEP s from 0."""
    c = Commitment(rule)
    out: list[Event] = []
    for i, p in enumerate(probas):
        out += c.update(i * STEP, p, True if known is None else known[i],
                        math.nan if remaining is None else remaining[i],
                        None if labels is None else labels[i])
    return out


def rising(values) -> list[list[float]]:
    """Three-class probabilities: class 0 at each of ``values``, the rest split."""
    return [[v, (1 - v) / 2, (1 - v) / 2] for v in values]


def kinds(events) -> list[tuple]:
    return [(e.kind, round(e.t, 9), e.target) for e in events]


def test_the_threshold_rule_commits_at_the_first_prediction_reaching_it():
    events = feed(ThresholdRule(0.8), rising([0.5, 0.6, 0.7, 0.8, 0.9, 0.95]))
    assert kinds(events) == [(COMMIT, 0.15, 0)]
    assert events[0].probability == pytest.approx(0.8)
    assert math.isnan(events[0].arrival)
    with_r = feed(ThresholdRule(0.8), rising([0.5, 0.9]), remaining=[1.0, 0.5])
    assert with_r[0].arrival == pytest.approx(0.05 + 0.5)


@pytest.mark.parametrize("hold", [0.05, 0.1, 0.2])
def test_hold_delays_the_commitment_by_exactly_hold(hold):
    probas = rising([0.5, 0.6, 0.7, 0.8, 0.9, 0.9, 0.9, 0.9, 0.9, 0.9])
    assert kinds(feed(ThresholdRule(0.8, hold), probas)) == [(COMMIT, round(0.15 + hold, 9), 0)]
    # a dip below the threshold starts the hold again
    dipped = rising([0.9, 0.5] + [0.9] * 8)
    assert kinds(feed(ThresholdRule(0.8, hold), dipped)) == [(COMMIT, round(0.1 + hold, 9), 0)]
    # another class taking over starts it again
    switch = [[0.9, 0.05, 0.05]] + [[0.05, 0.9, 0.05]] * 8
    assert kinds(feed(ThresholdRule(0.8, hold), switch)) == [(COMMIT, round(0.05 + hold, 9), 1)]


def test_the_threshold_rule_retracts_for_another_class_only():
    # class 0 commits, then only falls: it stands
    falls = rising([0.9, 0.6, 0.4, 0.3])
    assert kinds(feed(ThresholdRule(0.8), falls)) == [(COMMIT, 0.0, 0)]
    # class 1 reaches the threshold: retracted and committed anew at the same prediction
    takes = [[0.9, 0.05, 0.05], [0.5, 0.45, 0.05], [0.1, 0.85, 0.05]]
    events = feed(ThresholdRule(0.8), takes)
    assert kinds(events) == [(COMMIT, 0.0, 0), (RETRACT, 0.1, 0), (COMMIT, 0.1, 1)]
    assert events[1].probability == pytest.approx(0.1)


def test_the_label_rule_follows_the_labels():
    probas = rising([0.5] * 6)  # ignored
    labels = [None, None, 1, 1, None, 0]
    events = feed(LabelRule(), probas, labels=labels)
    assert kinds(events) == [(COMMIT, 0.1, 1), (RETRACT, 0.25, 1), (COMMIT, 0.25, 0)]
    assert kinds(feed(LabelRule(hold=0.1), probas, labels=[None, 2, 2, 2, 2, 2])) == [
        (COMMIT, 0.15, 2)]


def test_needed_is_price_over_price_plus_the_gain():
    rule = ExpectedGainRule(price=1.0, travel=0.4)
    for r in (0.05, 0.2, 0.4, 0.7, 5.0):
        assert rule.needed(r) == pytest.approx(1.0 / (1.0 + min(r, 0.4)))
    assert rule.needed(0.0) == math.inf and rule.needed(-0.3) == math.inf
    assert rule.needed(math.nan) == pytest.approx(1.0 / 1.4)  # unknown: the whole travel
    assert rule.needed(math.inf) == pytest.approx(1.0 / 1.4)


@settings(max_examples=100, deadline=None)
@given(st.floats(0.01, 50), st.floats(0.01, 5), st.one_of(st.floats(-2, 0), st.floats(1e-3, 10)))
def test_needed_is_the_break_even_of_the_criterion(price, travel, remaining):
    """Property: p * min(r, travel) >= (1 - p) * price exactly from needed(r) on."""
    need = ExpectedGainRule(price, travel).needed(remaining)
    if remaining <= 0:
        assert need == math.inf
        return
    gain = min(remaining, travel)
    assert need == pytest.approx(price / (price + min(remaining, travel)))
    assert need * gain == pytest.approx((1 - need) * price, rel=1e-9)


def test_the_expected_gain_rule_commits_once_the_criterion_holds_for_hold():
    rule = ExpectedGainRule(price=1.0, travel=0.4, hold=0.1, retract_below=0.3)
    # needed(0.4) = 1/1.4 = 0.714: reached at the 4th prediction (0.75), committed 0.1 s later
    p = [0.4, 0.5, 0.6, 0.75, 0.8, 0.85, 0.9]
    events = feed(rule, rising(p), remaining=[0.8] * len(p))
    assert kinds(events) == [(COMMIT, 0.25, 0)]
    # the forecast says 0.1 s remain: needed 1/1.1 = 0.909, never reached
    assert feed(rule, rising(p), remaining=[0.1] * len(p)) == []
    # the hand has arrived by the forecast (r <= 0): never
    assert feed(rule, rising([0.99] * 5), remaining=[0.0] * 5) == []


def test_retract_below_retracts_the_standing_commitment():
    rule = ExpectedGainRule(price=0.5, travel=0.4, hold=0.0, retract_below=0.5)
    events = feed(rule, rising([0.9, 0.7, 0.5, 0.49, 0.45]), remaining=[1.0] * 5)
    assert kinds(events) == [(COMMIT, 0.0, 0), (RETRACT, 0.15, 0)]
    assert events[1].probability == pytest.approx(0.49)


def test_no_known_reach_retracts_and_commits_nothing():
    for rule in (ThresholdRule(0.8), ExpectedGainRule(0.5, 0.4, 0.0), LabelRule()):
        p = rising([0.95] * 5)
        labels = [0] * 5
        events = feed(rule, p, known=[True, False, False, True, True], remaining=[1.0] * 5,
                      labels=labels)
        assert kinds(events) == [(COMMIT, 0.0, 0), (RETRACT, 0.05, 0), (COMMIT, 0.15, 0)], rule
    # the hold restarts after a prediction that is no known reach
    events = feed(ThresholdRule(0.8, 0.1), rising([0.95] * 6),
                  known=[True, True, False, True, True, True])
    assert kinds(events) == [(COMMIT, 0.25, 0)]


def test_a_rule_never_commits_what_it_retracts_at_once():
    """ExpectedGainRule with retract_below above the probability it commits at (price 0.25,
    travel 0.4: needed 0.385 < 0.5): the same evidence at every prediction must not retract and
    re-commit at every prediction."""
    rule = ExpectedGainRule(price=0.25, travel=0.4, hold=0.0, retract_below=0.5)
    events = feed(rule, [[0.45, 0.3, 0.25]] * 5, remaining=[1.0] * 5)
    assert len([e for e in events if e.kind == RETRACT]) == 0, (
        f"BUG rules.ExpectedGainRule: commits at p=0.45 >= needed 0.385, then retracts it "
        f"(0.45 < retract_below 0.5) and re-commits at every prediction: {kinds(events)}")


@given(st.lists(st.tuples(st.integers(0, 2), st.floats(0.34, 1.0), st.booleans()), max_size=30),
       st.sampled_from([ThresholdRule(0.6, 0.1), ExpectedGainRule(1.0, 0.4, 0.05, 0.4),
                        ThresholdRule(0.9)]))
@settings(max_examples=100, deadline=None)
def test_events_alternate_and_retract_what_stands(rows, rule):
    """Property: at most one commitment stands; a retraction names it; times never decrease."""
    probas, known = [], []
    for k, p, ok in rows:
        row = np.full(3, (1 - p) / 2)
        row[k] = p
        probas.append(row)
        known.append(ok)
    events = feed(rule, probas, known=known, remaining=[0.6] * len(rows))
    standing = None
    for e in events:
        if e.kind == COMMIT:
            assert standing is None
            standing = e
        else:
            assert standing is not None and e.target == standing.target
            standing = None
    assert [e.t for e in events] == sorted(e.t for e in events)


@pytest.mark.parametrize("rule", [LabelRule(), LabelRule(0.2), ThresholdRule(0.7, 0.1),
                                  ExpectedGainRule(2.0, 0.3, 0.2, 0.4)])
def test_rule_from_reads_describe_back(rule):
    described = describe(rule)
    assert described["rule"] == rule.name and "name" not in described
    assert rule_from(described) == rule
    assert rule_from(json.loads(json.dumps(described))) == rule
    assert rule_from({"price": 2.0}) == ExpectedGainRule(price=2.0)  # the default rule


@pytest.mark.parametrize(("values", "named"), [
    ({"rule": "threshold", "threshold": 1.5}, "threshold"),
    ({"rule": "threshold", "threshold": math.nan}, "threshold"),
    ({"rule": "threshold", "hold": -0.1}, "hold"),
    ({"rule": "threshold", "threshold": True}, "threshold"),
    ({"rule": "expected_gain", "price": -1.0}, "price"),
    ({"rule": "expected_gain", "travel": 11.0}, "travel"),
    ({"rule": "expected_gain", "retract_below": 1.2}, "retract_below"),
    ({"rule": "expected_gain", "hold": "0.1"}, "hold"),
    ({"rule": "expected_gain", "gain": 1.0}, "gain"),
    ({"rule": "expected_gain", "name": "x"}, "name"),
    ({"rule": "majority"}, "majority"),
])
def test_bad_rule_values_are_errors_naming_them(values, named):
    with pytest.raises(ValueError, match=named):
        rule_from(values)


@pytest.mark.parametrize("hold", [-1.0, math.nan, "0.1"])
def test_the_label_rule_checks_its_hold(hold):
    try:
        rule_from({"rule": "label", "hold": hold})
    except ValueError as exc:
        assert "hold" in str(exc)
    else:
        pytest.fail(f"BUG rules.LabelRule: hold={hold!r} accepted (no __post_init__ check)")


# --- the scores -----------------------------------------------------------------------------


def result(handover, arrival, idle, lead, commitments, wrong, safety) -> ReachResult:
    return ReachResult(arrival, handover, handover - arrival, idle, lead, commitments, wrong,
                       safety, 0, np.zeros((1, 3)))


def test_summarise_sums_medians_and_rates():
    results = [result(2.0, 1.5, 1.0, 0.0, 0, 0, 0.0),
               result(1.5, 1.5, 0.5, 0.2, 1, 0, 0.1),
               result(3.0, 2.0, 1.5, 0.5, 3, 2, 0.3)]
    s = summarise(results)
    assert s == pytest.approx({
        "reaches": 3, "task_s": 6.5, "idle_s": 3.0, "wait_s": 1.5, "safety_s": 0.4,
        "lead_median_s": 0.2, "lead_median_committed_s": 0.35, "committed_share": 2 / 3,
        "commitments_per_100": 400 / 3, "wrong_per_100": 200 / 3})
    json.dumps(s)
    assert all(type(v) in (int, float) for v in s.values())
    assert summarise([]) == {"reaches": 0}
    none = summarise([result(2.0, 1.5, 1.0, 0.0, 0, 0, 0.0)] * 2)
    assert none["lead_median_committed_s"] == 0.0 and none["committed_share"] == 0.0


def test_compared_against_the_reactive_robot():
    base = summarise([result(6.0, 5.0, 4.0, 0.0, 0, 0, 0.5), result(4.0, 3.0, 0.0, 0, 0, 0, 0)])
    ours = summarise([result(4.0, 4.0, 1.0, 0.5, 1, 0, 0.7), result(4.0, 3.0, 0.0, 0, 0, 0, 0)])
    out = compared({REACTIVE: base, "commitment": ours, "empty": {"reaches": 0}})
    assert out["commitment"]["task_change"] == pytest.approx(8.0 / 10.0 - 1.0)
    assert out["commitment"]["idle_change"] == pytest.approx(1.0 / 4.0 - 1.0)
    assert out["commitment"]["safety_change_s"] == pytest.approx(0.2)
    assert out[REACTIVE]["task_change"] == 0.0 and out[REACTIVE]["idle_change"] == 0.0
    assert "task_change" not in out["empty"]
    assert "task_s" in out["commitment"] and "task_change" not in ours  # a copy
    assert "task_change" not in compared({"commitment": ours})["commitment"]
    idle_free = compared({REACTIVE: summarise([result(2.0, 2.0, 0.0, 0, 0, 0, 0)]),
                          "x": summarise([result(2.0, 2.0, 0.5, 0, 0, 0, 0)])})
    assert idle_free["x"]["idle_change"] == 0.0  # no idle time to compare with


# --- the tuning -----------------------------------------------------------------------------

TUNE_RATE = 100.0
# Targets 0 and 1 10 cm apart, far from the feeder and from the hands: a commitment to the wrong
# one of the two costs nothing, it brings the arm nearer.
TUNE = Scene(("a", "b", "c"), np.array([[0.5, 0.0, 0.0], [0.5, 0.1, 0.0], [0.5, -0.3, 0.0]]),
             np.array([1.0, 0.05, 0.0]), START)


def scripted_trace(true: int, spike: bool) -> Trace:
    """A hand to the stop nearest target ``true`` (arriving at 1.44 s); the true class's
    probability rising from 0.5 at 1.0 s by 0.05 a prediction to 1; with ``spike`` class 0 at
    0.6 from 0.3 to 0.5 s (five predictions)."""
    stop = TUNE.targets[true] - np.array([0.5, 0.0, 0.0])
    hand = straight_hand(TUNE_RATE, stop - np.array([0.45, 0, 0]), stop)
    t = np.round(np.arange(0.0, len(hand) / TUNE_RATE, STEP), 9)
    proba = np.full((len(t), 3), 1 / 3)
    for i, ti in enumerate(t):
        p = round(min(0.5 + (ti - 1.0), 1.0), 9) if ti >= 1.0 - 1e-9 else None
        if p is not None:
            proba[i] = (1 - p) / 2
            proba[i, true] = p
        elif spike and 0.3 - 1e-9 <= ti <= 0.5 + 1e-9:
            proba[i] = [0.6, 0.2, 0.2]
    return Trace(hand, TUNE_RATE, t, proba, np.ones(len(t), bool), np.full(len(t), math.nan),
                 np.full(len(t), -1), TUNE.classes[true], "p1")


def test_tune_picks_the_best_candidate_under_the_cap():
    traces = [scripted_trace(0, False), scripted_trace(1, True)]
    assert events_of(traces[1], ThresholdRule(0.5))[0].target == 0  # the spike misleads
    # no cap: the lowest threshold at once commits earliest (wrongly on the second trace, which
    # costs nothing here)
    best, table = tune(traces, TUNE, SPEC, "threshold", max_wrong=100.0)
    assert best == ThresholdRule(0.5, 0.0)
    assert table[0]["wrong_per_100"] == 50.0
    # the cap: 0.65 is the lowest threshold above the spike, and a hold long enough to outlast
    # it (0.3 s) comes later than 0.65 does
    best, table = tune(traces, TUNE, SPEC, "threshold")
    assert best == ThresholdRule(0.65, 0.0)
    assert rule_from({k: table[0][k] for k in ("rule", "threshold", "hold")}) == best
    assert table[0]["wrong_per_100"] == 0.0
    assert len(table) == len(candidates("threshold", 0.4))
    ok = [row["wrong_per_100"] <= MAX_WRONG_PER_100 for row in table]
    assert ok == sorted(ok, reverse=True)  # every row within the cap first
    within = [row["task_s"] for row, good in zip(table, ok) if good]
    assert within == sorted(within)
    beyond = [(row["wrong_per_100"], row["task_s"]) for row, good in zip(table, ok) if not good]
    assert beyond == sorted(beyond)
    # the chosen one's scores are its own reaches'
    chosen = [simulate_reach(tr.hand, tr.rate_hz, events_of(tr, best), TUNE, SPEC)
              for tr in traces]
    assert table[0]["task_s"] == pytest.approx(summarise(chosen)["task_s"])
    # none within a cap below zero: the fewest wrong, then the lowest task time
    best, _ = tune(traces, TUNE, SPEC, "threshold", max_wrong=-1.0)
    assert best == ThresholdRule(0.65, 0.0)


def test_tune_expected_gain_keeps_the_travel_and_the_cap():
    traces = [scripted_trace(0, False), scripted_trace(1, True)]
    best, table = tune(traces, TUNE, SPEC, "expected_gain", travel=0.44)
    assert isinstance(best, ExpectedGainRule) and best.travel == 0.44
    assert table[0]["wrong_per_100"] <= MAX_WRONG_PER_100
    assert table[0]["task_s"] == min(r["task_s"] for r in table
                                     if r["wrong_per_100"] <= MAX_WRONG_PER_100)
    with pytest.raises(ValueError, match="at least one trace"):
        tune([], TUNE, SPEC)
    with pytest.raises(ValueError, match="label"):
        candidates("label", 0.4)


# --- the online commitment ------------------------------------------------------------------

CLASSES = ("a", "b", "c")
STAMP = 1_700_000_000_123_456_789
KEYS = {"state", "target", "movement", "stamp", "start", "arrival", "probability", "rule"}


def prediction(p0: float, label: str | None = None, reason: str | None = None) -> Prediction:
    return Prediction(np.array([p0, (1 - p0) / 2, (1 - p0) / 2]), label, np.zeros(3),
                      np.zeros((0, 3)), reason)


def test_the_online_commitment_message_layout():
    rule = ThresholdRule(0.8)
    oc = OnlineCommitment(rule)
    assert oc.update(7, STAMP, 21, 100.0, CLASSES, prediction(0.5), 0.6) == []
    later = STAMP + 50_000_000
    [m] = oc.update(7, later, 26, 100.0, CLASSES, prediction(0.9), 0.4)
    assert set(m) == KEYS
    start = STAMP - 200_000_000  # 21 samples at 100 Hz: the first 0.2 s before the stamp
    assert m == {"state": "commit", "target": "a", "movement": 7, "stamp": later,
                 "start": start, "arrival": later + 400_000_000,
                 "probability": pytest.approx(0.9), "rule": describe(rule)}
    assert oc.standing is not None and oc.standing.t == pytest.approx(0.25)
    [m] = oc.update(7, later + 50_000_000, 31, 100.0, CLASSES,
                    prediction(0.05, reason=RETURN))
    assert (m["state"], m["target"], m["stamp"], m["arrival"]) == (
        "retract", "a", later + 50_000_000, None)
    assert oc.standing is None
    assert OnlineCommitment(None).update(1, STAMP, 21, 100.0, CLASSES, prediction(0.99)) == []


def test_a_new_movement_releases_the_standing_commitment():
    oc = OnlineCommitment(ThresholdRule(0.8))
    [c] = oc.update(3, STAMP, 21, 100.0, CLASSES, prediction(0.9), 0.4)
    out = oc.update(4, STAMP + NS, 11, 100.0, CLASSES, prediction(0.9), 0.4)
    assert [m["state"] for m in out] == ["release", "commit"]
    release, commit = out
    assert set(release) == KEYS
    assert release["movement"] == 3 and release["target"] is None
    assert release["start"] == c["start"]
    assert commit["movement"] == 4 and commit["start"] == STAMP + NS - 100_000_000
    assert oc.end() == [{**commit, "state": "release", "target": None}]
    assert oc.end() == [] and oc.standing is None
    nothing = OnlineCommitment(ThresholdRule(0.8))
    nothing.update(1, STAMP, 21, 100.0, CLASSES, prediction(0.5))
    assert nothing.update(2, STAMP + NS, 21, 100.0, CLASSES, prediction(0.5)) == []


def test_a_prediction_after_the_end_of_its_movement_is_no_crash():
    oc = OnlineCommitment(ThresholdRule(0.8))
    oc.update(5, STAMP, 21, 100.0, CLASSES, prediction(0.9), 0.4)
    oc.end()
    try:
        out = oc.update(5, STAMP + 50_000_000, 26, 100.0, CLASSES, prediction(0.9), 0.3)
    except AttributeError as exc:
        pytest.fail(f"BUG online.OnlineCommitment: update() of the movement end() ended "
                    f"raises {exc!r} (its state is None, the movement id unchanged)")
    assert all(m["movement"] == 5 for m in out)


def test_late_predictions_of_an_ended_movement_are_left_out():
    oc = OnlineCommitment(ThresholdRule(0.8))
    oc.update(5, STAMP, 21, 100.0, CLASSES, prediction(0.9), 0.4)
    [release] = oc.end(5)
    assert release["state"] == "release" and release["movement"] == 5
    assert oc.update(5, STAMP + 50_000_000, 26, 100.0, CLASSES, prediction(0.9)) == []
    [m] = oc.update(6, STAMP + NS, 21, 100.0, CLASSES, prediction(0.9))
    assert (m["state"], m["movement"]) == ("commit", 6)
    assert oc.end(5) == [] and oc.standing is not None  # an older id ends nothing newer


def test_labels_online_drive_the_label_rule():
    oc = OnlineCommitment(LabelRule())
    start = STAMP - 200_000_000
    assert oc.label(1, STAMP, start, CLASSES, None) == []
    [m] = oc.label(1, STAMP + 10_000_000, start, CLASSES, "b")
    assert (m["state"], m["target"], m["probability"], m["start"]) == ("commit", "b", 1.0, start)
    assert m["stamp"] == STAMP + 10_000_000 and m["arrival"] is None
    assert oc.label(1, STAMP + 20_000_000, start, CLASSES, None) == []  # None keeps it
    out = oc.label(1, STAMP + 30_000_000, start, CLASSES, "c")
    assert [(m["state"], m["target"]) for m in out] == [("retract", "b"), ("commit", "c")]
    [m] = oc.label(1, STAMP + 40_000_000, start, CLASSES, None, known=False)
    assert (m["state"], m["target"]) == ("retract", "c")


def test_the_label_rule_commits_online_on_the_label():
    oc = OnlineCommitment(LabelRule())
    out = oc.update(1, STAMP, 21, 100.0, CLASSES, prediction(0.9, label="a"), 0.4)
    assert [(m["state"], m["target"]) for m in out] == [("commit", "a")], (
        "BUG online.OnlineCommitment.update: the prediction's label is not passed to "
        "Commitment.update, so the paper's LabelRule never commits online")


def test_encode_decode_round_trip_and_errors():
    oc = OnlineCommitment(ExpectedGainRule(0.5, 0.4, 0.0, 0.3))
    messages = oc.update(2, STAMP, 21, 100.0, CLASSES, prediction(0.95), 0.5) + oc.end()
    assert [m["state"] for m in messages] == ["commit", "release"]
    for m in messages:
        text = encode(m)
        assert decode(text) == m
        assert json.loads(text) == m
    good = json.loads(encode(messages[0]))
    with pytest.raises(ValueError, match="not JSON"):
        decode("{state: commit")
    with pytest.raises(ValueError, match="stamp"):
        decode(json.dumps({k: v for k, v in good.items() if k != "stamp"}))
    with pytest.raises(ValueError, match="maybe"):
        decode(json.dumps(good | {"state": "maybe"}))
    with pytest.raises(ValueError, match="stamp"):
        decode(json.dumps(good | {"stamp": "soon"}))
    with pytest.raises(ValueError, match="target"):
        decode(json.dumps(good | {"target": None}))  # a commitment names its target
    assert decode(json.dumps(good | {"state": "release", "target": None}))["target"] is None


@pytest.mark.parametrize("text", ["3", "null", "[1, 2]", '"commit"'])
def test_decode_of_json_that_is_no_object_is_a_value_error(text):
    try:
        decode(text)
    except ValueError:
        pass
    except Exception as exc:  # the bug: any other error
        pytest.fail(f"BUG online.commitment.decode({text!r}) raises {type(exc).__name__}: "
                    f"{exc} instead of a ValueError")
    else:
        pytest.fail(f"decode({text!r}) accepted")


# --- the pictures ---------------------------------------------------------------------------


def test_timeline_writes_a_png(tmp_path):
    rate = 100.0
    reaches = []
    for target, wrong in ((0, False), (1, True)):
        stop = FAR.targets[target] - np.array([0.5, 0.0, 0.0])
        hand = straight_hand(rate, stop - np.array([0.45, 0, 0]), stop)
        events = {"reactive": [],
                  "commitment": [Event(COMMIT, 0.3, 1 - target if wrong else target, 0.9),
                                 *([Event(RETRACT, 0.8, 1 - target, 0.3),
                                    Event(COMMIT, 0.9, target, 0.85)] if wrong else [])]}
        results = {p: simulate_reach(hand, rate, e, FAR, SPEC) for p, e in events.items()}
        reaches.append((hand, rate, results, events))
    out = timeline(tmp_path / "sub" / "timeline.png", reaches, FAR, title="two reaches")
    assert out == tmp_path / "sub" / "timeline.png"
    assert out.stat().st_size > 1000 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    one = timeline(tmp_path / "one.png", [reaches[0]], FAR)
    assert one.stat().st_size > 1000
    assert not list(tmp_path.glob(".*.tmp"))


def test_lead_vs_wrong_writes_a_png(tmp_path):
    curve = [{"lead_median_s": 0.1 * k, "wrong_per_100": 1.5 * k} for k in range(6)]
    curves = {"threshold": curve, "commitment": [dict(c, lead_median_s=c["lead_median_s"] + 0.2)
                                                 for c in curve],
              "paper": [{"lead_median_s": 0.3, "wrong_per_100": 8.0}]}
    out = lead_vs_wrong(tmp_path / "lead.png", curves,
                        tuned={"commitment": curve[2] | {"lead_median_s": 0.6}})
    assert out.stat().st_size > 1000 and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert lead_vs_wrong(tmp_path / "plain.png", curves).stat().st_size > 1000


def test_the_robot_loop_tells_reaches_returns_rests_and_unknown_targets():
    """A scripted pose stream at 100 Hz: a reach to a known target, the way back, a reach to
    a point 0.3 m from every target, and back; each still for 0.5 s. The loop scores the one
    known reach, counts the two returns, the one reach for an unknown target and the
    rests; a commitment in the unknown reach is a false one."""
    from promp_predictor.online.robot_loop import RobotLoop, replayed
    from promp_predictor.online.segmenter import SegmenterConfig

    start = np.zeros(3)
    targets = np.array([[0.3, 0.0, 0.0], [0.0, 0.3, 0.0]])
    scene = Scene(("a", "b"), targets, np.array([0.2, 0.2, 0.4]), start)
    far = np.array([0.3, 0.3, 0.3])  # 0.3 m from both targets, nearer them than the start
    legs = [(start, targets[0]), (targets[0], start), (start, far), (far, start)]
    poses, t = [], 0.0
    for a, b in legs:
        for _k in range(50):  # still
            poses.append((round(t * NS) + NS, "w", a.tolist()))
            t += 0.01
        for k in range(1, 101):  # 1 s, minimum jerk
            s = k / 100
            poses.append((round(t * NS) + NS, "w", (a + (b - a) * (10 * s**3 - 15 * s**4
                                                                   + 6 * s**5)).tolist()))
            t += 0.01
    for _k in range(50):
        poses.append((round(t * NS) + NS, "w", start.tolist()))
        t += 0.01
    loop = RobotLoop(scene, RobotSpec(), SegmenterConfig(rate_hz=100.0), ("reactive", "c"))
    in_far = NS + round(4.0 * NS)  # a stamp during the reach for the unknown target
    loop.message("c", {"state": "commit", "target": "a", "stamp": in_far, "probability": 0.9})
    rows = replayed(loop, poses)
    r = loop.results
    assert len(r.reaches["reactive"]) == 1 and r.reaches["reactive"][0].target == 0
    assert r.unknown == 1 and r.returns == 2, rows
    assert r.false_commitments == {"reactive": 0, "c": 1}
    assert sum(row["unknown"] for row in rows) == 1
