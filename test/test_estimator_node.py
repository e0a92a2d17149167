"""The friction estimator node on the graph, driven through its topics by the test.

The test plays plant and controller: it publishes each state on
/furuta/joint_states and the command answering it on /furuta/command, and
waits for the node's estimate of that state before it sends the next one, so
the command always reaches the node before the next state.
"""
import math
import signal

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from conftest import PARAMS, node_argv
from furuta_common import msgs, topics
from furuta_common.graph import GraphError
from furuta_common.qos import RECORD_QOS
from furuta_friction.estimator_params import ESTIMATOR_TABLE, settings_from_values
from furuta_friction.models import FRICTION_MODELS
from furuta_friction.rls import FrictionEstimator
from furuta_sim.effects import SEED_NOISE_SIGMA
from furuta_sim.linear import discrete_model
from furuta_sim.model import PendulumParameters

pytestmark = pytest.mark.graph
NODE = "furuta_friction"
MODULE = "furuta_friction.estimator_node"
LAYOUT = topics.FRICTION_ESTIMATE_LAYOUT
H_NS = 10_000_000
T0_NS = 100 * 10 ** 9          # stamps start at 100 s
FC, FV, FO = 0.03, 0.002, 0.003
TRUTH = {"coulomb": FC, "viscous": FV, "offset": FO}
ZOH = discrete_model(PendulumParameters(), 0.01, "zoh")


def start_estimator(group, *extra):
    return group.start("estimator", node_argv(MODULE, [PARAMS / "furuta_friction.yaml"],
                                              ["min_speed:=0.0", *extra]))


def field(msg, name):
    return msg.data[LAYOUT.index(name)]


def stamp_s(k):
    return msgs.stamp_seconds(msgs.time_msg(T0_NS + k * H_NS))


def trajectory(n, seed=1, noise=True):
    """States of the zoh model under LQR tracking of a sinusoidal arm reference.

    The command is u = u_lin + f: the controller cancels the true friction
    f = fc sign(v) + fv v + fo, v the mean arm velocity of the interval, so
    x_{k+1} = Ad x_k + Bd (u_k - f_k) exactly, and the arm slides through
    every velocity reversal. Returns [(measured x_k as floats, u_k)].
    """
    Ad, Bd = ZOH.Ad, ZOH.Bd[:, 0]
    P = solve_discrete_are(Ad, Bd[:, None], np.diag([10.0, 1.0, 1.0, 1.0]), np.eye(1))
    K = np.linalg.solve(1.0 + Bd[None] @ P @ Bd[:, None], Bd[None] @ P @ Ad)[0]
    rng = np.random.default_rng(seed)
    amp, w = 0.5, 2 * math.pi * 0.8
    x = np.zeros(4)
    out = []
    for k in range(n):
        t = 0.01 * k
        xm = x + (np.array(SEED_NOISE_SIGMA) * rng.standard_normal(4) if noise else 0.0)
        ref = np.array([0.0, 0.0, amp * math.sin(w * t), amp * w * math.cos(w * t)])
        u_lin = float(-(K @ (xm - ref)))
        x_next = Ad @ x + Bd * u_lin
        v = 0.5 * (x[3] + x_next[3])
        f = FC * np.sign(v) + FV * v + FO
        out.append(([float(c) for c in xm], float(u_lin + f)))
        x = x_next
    return out


class Driver:
    """Plays plant and controller for the estimator, one sample at a time."""

    PRIMING_K = -1000

    def __init__(self, client):
        self.client = client
        self.state_pub = client.publisher(JointState, topics.JOINT_STATES, RECORD_QOS)
        self.command_pub = client.publisher(Float64MultiArray, topics.COMMAND, RECORD_QOS)
        self.estimates = []
        sub = client.node.create_subscription(Float64MultiArray, topics.FRICTION_ESTIMATE,
                                              self.estimates.append, RECORD_QOS)
        client.wait_for_nodes([NODE])
        client.wait_for(lambda: self.state_pub.get_subscription_count() >= 1
                        and self.command_pub.get_subscription_count() >= 1
                        and sub.get_publisher_count() >= 1, 20.0, "matched topics")
        # Until both ends have matched, a state or its estimate may be lost: send a
        # priming state (far from the test's stamps, so no interval) until one comes back.
        for _ in range(20):
            self.state_pub.publish(msgs.joint_state(T0_NS + self.PRIMING_K * H_NS,
                                                    (0.0, 0.0, 0.0, 0.0)))
            try:
                client.wait_for(lambda: bool(self.estimates), 0.5, "the priming estimate")
                break
            except GraphError:
                continue
        else:
            raise AssertionError("the estimator never answered a state")

    def state(self, k, x, u=None):
        """Publish state k with its command u (if given); return the node's estimate of k.

        The command goes out just before its state, keyed by the state's
        stamp: the node then has it long before state k + 1, which is sent
        only once this estimate is back. (Sent after its state, the node may
        take the next state first: see test_lockstep_order_loses_no_interval.)
        """
        n = len(self.estimates)
        stamp = stamp_s(k)
        mine = lambda: [m for m in self.estimates[n:]                   # noqa: E731
                        if field(m, "stamp_s") == pytest.approx(stamp, abs=1e-9)]
        if u is not None:
            self.command(k, u)
        self.state_pub.publish(msgs.joint_state(T0_NS + k * H_NS, x))
        self.client.wait_for(lambda: bool(mine()), 10.0, f"the estimate of state {k}")
        assert len(mine()) == 1, "one estimate per state"
        return mine()[0]

    def command(self, k, u):
        self.command_pub.publish(msgs.command(u, stamp_s(k)))

    def run(self, samples, first_k=0, replica=None):
        """Send samples[i] as state first_k + i, then its command; return the estimates."""
        out = []
        for i, (x, u) in enumerate(samples):
            k = first_k + i
            out.append(self.state(k, x, u))
            if replica is not None and i > 0:
                replica.update(samples[i - 1][0], samples[i - 1][1], x)
        return out


def replica(**overrides):
    """The estimator the node should be running, in this process."""
    values = ESTIMATOR_TABLE.resolve({"min_speed": 0.0, **overrides})
    return FrictionEstimator(settings_from_values(values))


def coefficients(msg):
    return np.array([field(msg, n) for n in ("coulomb", "viscous", "offset")])


# ------------------------------------------------------------------ estimate
def test_estimate_converges_to_the_true_friction(graph):
    group, client = graph
    start_estimator(group)
    driver = Driver(client)
    samples = trajectory(1000)
    local = replica()
    estimates = driver.run(samples, replica=local)

    assert estimates[0].layout.dim[0].label == ",".join(LAYOUT)
    assert len(estimates[0].data) == len(LAYOUT)
    for k, msg in enumerate(estimates):
        assert field(msg, "stamp_s") == pytest.approx(stamp_s(k), abs=1e-9)
        assert field(msg, "updates") == k            # every interval used
        assert field(msg, "model") == list(FRICTION_MODELS).index("coulomb_viscous_offset")
        assert field(msg, "velocity") == samples[k][0][3]
    assert math.isnan(field(estimates[0], "measurement"))     # no interval yet
    assert all(math.isfinite(field(m, "measurement")) for m in estimates[1:])
    last = estimates[-1]
    np.testing.assert_allclose(coefficients(last), local.coefficients, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose([field(last, f"var_{n}") for n in ("coulomb", "viscous",
                                                                     "offset")],
                               local.rls.P.diagonal(), rtol=1e-9)
    assert field(last, "friction_now") == pytest.approx(
        local.friction_at(samples[-1][0][3]), rel=1e-9)
    np.testing.assert_allclose(coefficients(last), [FC, FV, FO], rtol=0.05)
    # the measurement of the last interval is the regression's f
    y = local.settings.regression.measurement(samples[-2][0], samples[-2][1], samples[-1][0])
    assert field(last, "measurement") == pytest.approx(y, rel=1e-12)


def test_coulomb_model_publishes_nan_for_missing_coefficients(graph):
    group, client = graph
    start_estimator(group, "friction_model:=coulomb")
    driver = Driver(client)
    samples = trajectory(400, seed=2)
    local = replica(friction_model="coulomb")
    estimates = driver.run(samples, replica=local)
    last = estimates[-1]
    assert field(last, "model") == 0
    assert field(last, "updates") == len(samples) - 1
    for name in ("viscous", "offset", "var_viscous", "var_offset"):
        assert math.isnan(field(last, name)), name
    assert field(last, "coulomb") == pytest.approx(local.coefficients[0], rel=1e-9)
    # Coulomb alone absorbs fv |v| and fo sign(v): the least-squares fit of f by fc sign(v).
    v = np.array([0.5 * (a[0][3] + b[0][3]) for a, b in zip(samples, samples[1:])])
    fit = FC + FV * np.mean(np.abs(v)) + FO * np.mean(np.sign(v))
    assert field(last, "coulomb") == pytest.approx(fit, rel=0.05)
    assert field(last, "coulomb") > FC * 1.03


# ---------------------------------------------------------------- parameters
def test_bad_parameters_are_refused_and_the_estimate_kept(graph):
    group, client = graph
    start_estimator(group, "initial.coulomb:=0.01", "initial.viscous:=0.001",
                    "initial.offset:=0.002")
    driver = Driver(client)
    samples = trajectory(101)
    estimates = driver.run(samples)
    learnt = coefficients(estimates[-1])
    assert field(estimates[-1], "updates") == 100
    assert np.all(np.abs(learnt - [0.01, 0.001, 0.002]) > 1e-4)

    for change, words in (({"forgetting": 0.0}, "forgetting"),
                          ({"forgetting": 1.5}, "forgetting"),
                          ({"initial_covariance": -1.0}, "initial_covariance"),
                          ({"friction_model": "nonsense"}, "friction_model")):
        ok, reason = client.set_parameters(NODE, change)
        assert not ok, change
        assert words in reason, reason
    assert client.get_parameters(NODE, ["forgetting", "initial_covariance",
                                        "friction_model"]) == {
        "forgetting": 0.9999, "initial_covariance": 1.0,
        "friction_model": "coulomb_viscous_offset"}
    # Nothing restarted: the same state again is skipped (no interval) and shows the estimate.
    again = driver.state(100, samples[-1][0])
    assert field(again, "updates") == 100
    np.testing.assert_array_equal(coefficients(again), learnt)

    ok, reason = client.set_parameters(NODE, {"friction_model": "coulomb_offset"})
    assert ok, reason
    assert client.get_parameters(NODE, ["friction_model"]) == {
        "friction_model": "coulomb_offset"}
    restarted = driver.state(100, samples[-1][0])
    assert field(restarted, "updates") == 0
    assert field(restarted, "model") == list(FRICTION_MODELS).index("coulomb_offset")
    assert field(restarted, "coulomb") == 0.01 and field(restarted, "offset") == 0.002
    assert math.isnan(field(restarted, "viscous"))
    assert field(restarted, "var_coulomb") == 1.0 and field(restarted, "var_offset") == 1.0
    # and it learns again from there
    follow = trajectory(103)[101:]
    after = driver.run(follow, first_k=101)
    assert [field(m, "updates") for m in after] == [1, 2]


def test_reset_service_restarts_the_estimate(graph):
    group, client = graph
    start_estimator(group)
    driver = Driver(client)
    samples = trajectory(81)
    estimates = driver.run(samples)
    assert field(estimates[-1], "updates") == 80
    assert np.all(np.abs(coefficients(estimates[-1])) > 1e-4)

    response = client.call(Trigger, f"/{NODE}/reset")
    assert response.success
    again = driver.state(80, samples[-1][0])      # same stamp: no interval, just the estimate
    assert field(again, "updates") == 0
    np.testing.assert_array_equal(coefficients(again), [0.0, 0.0, 0.0])
    assert [field(again, f"var_{n}") for n in ("coulomb", "viscous", "offset")] == [1.0] * 3
    after = driver.run(trajectory(83)[81:], first_k=81)
    assert [field(m, "updates") for m in after] == [1, 2]


def test_lockstep_order_loses_no_interval(graph):
    """State k, then its command, then at once state k + 1, as a lockstep graph runs.

    The contract holds (each command is out before the next state), so every
    interval must be used.
    """
    group, client = graph
    start_estimator(group)
    driver = Driver(client)
    samples = trajectory(300, seed=3)
    estimates = []
    for k, (x, u) in enumerate(samples):
        estimates.append(driver.state(k, x))
        driver.command(k, u)
    skipped = [k for k, m in enumerate(estimates) if k and math.isnan(field(m, "measurement"))]
    assert skipped == [], f"{len(skipped)} of {len(samples) - 1} intervals not used"
    assert field(estimates[-1], "updates") == len(samples) - 1


# --------------------------------------------------------------------- gaps
def test_an_interval_with_a_missing_sample_is_not_used(graph):
    group, client = graph
    start_estimator(group)
    driver = Driver(client)
    samples = trajectory(40)
    first = driver.run(samples[:20])
    assert field(first[-1], "updates") == 19
    # Sample 20 is lost: 21 follows 19, 20 ms later.
    gap = driver.run(samples[21:22], first_k=21)[0]
    assert field(gap, "updates") == 19
    assert math.isnan(field(gap, "measurement"))
    np.testing.assert_array_equal(coefficients(gap), coefficients(first[-1]))
    # The next interval (21 -> 22) is whole again.
    after = driver.run(samples[22:25], first_k=22)
    assert [field(m, "updates") for m in after] == [20, 21, 22]


def test_an_interval_without_its_command_is_not_used(graph):
    group, client = graph
    start_estimator(group)
    driver = Driver(client)
    samples = trajectory(30)
    first = driver.run(samples[:10])
    assert field(first[-1], "updates") == 9
    used = driver.state(10, samples[10][0])        # state 10 is not answered
    assert field(used, "updates") == 10
    skipped = driver.state(11, samples[11][0], samples[11][1])
    assert field(skipped, "updates") == 10              # 9 -> 10 used, 10 -> 11 not
    assert math.isnan(field(skipped, "measurement"))
    after = driver.run(samples[12:14], first_k=12)
    assert [field(m, "updates") for m in after] == [11, 12]


# ----------------------------------------------------------------- lifetime
def test_node_stops_on_sigint(graph):
    group, client = graph
    proc = start_estimator(group)
    client.wait_for_nodes([NODE])
    proc.popen.send_signal(signal.SIGINT)
    assert proc.popen.wait(timeout=10) == 0
