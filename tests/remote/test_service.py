"""``armctl serve`` on the twin in one process, over loopback Zenoh (tcp/127.0.0.1, peer mode, multicast scouting
off), with clients in this process and in others. Nothing here bounds wall-clock time tightly: a loaded machine
only makes things slower, never wrong."""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
import zenoh

from armctl.errors import RemoteError, ServerLost
from armctl.motion.controller import Controller
from armctl.motion.planning import relative_goal
from armctl.motion.trajectory import Trajectory
from armctl.remote.backend import RemoteBackend
from armctl.remote.client import ArmClient
from armctl.remote.discovery import list_served_arms
from armctl.remote.messages import MAX_TRAJECTORY_BYTES, encode_joint_trajectory
from armctl.remote.requests import MAX_JSON_BYTES
from armctl.twin.backend import MujocoBackend
from tests.helpers import assert_clean_error, load, run_armctl
from tests.remote.helpers import CONFIG, Served, client_process, serve, sim_bus, wait_until

ARM = load("wx250s")
DEADMAN = "2.0"  # s: a loaded machine pauses client or server up to ~1 s (200 ms: tests/remote/test_control.py)


@pytest.fixture(scope="module")
def served() -> Iterator[Served]:
    server = serve("--deadman", DEADMAN)
    yield server
    assert server.stop() == 0, "".join(server.stderr)


@pytest.fixture
def client(served: Served) -> Iterator[ArmClient]:
    with ArmClient(served.endpoint, client_name="pytest") as c:
        yield c


def _home(client: ArmClient) -> None:
    client.acquire()
    client.jog(named="home")
    client.release()


def test_served_arms_are_listed_by_their_liveliness_tokens(served: Served) -> None:
    arms = list_served_arms(served.endpoint)
    assert [a.name for a in arms] == ["wx250s"]
    assert arms[0].joints == ARM.joint_names and arms[0].gripper == "gripper" and arms[0].backend == "sim"
    assert served.info["joint_states_key"].startswith("0/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_")


def test_the_cli_lists_the_served_arm_and_jogs_it_remotely(served: Served) -> None:
    """`armctl scan --remote` finds the served arm; `jog --backend remote --connect` moves it through the
    server's planner and gate and reports the measured pose (the installed command, as a user runs it)."""
    listed = run_armctl("scan", "--remote", served.endpoint, "--json")
    assert listed.returncode == 0, listed.stderr
    (arm,) = json.loads(listed.stdout)["arms"]
    assert arm["name"] == "wx250s" and arm["joints"] == list(load("wx250s").joint_names)
    jog = run_armctl("jog", CONFIG, "--dz", "-10mm", "--backend", "remote", "--connect", served.endpoint, "--json")
    assert jog.returncode == 0, jog.stderr
    assert json.loads(jog.stdout.strip().splitlines()[-1])["pos_err_m"] < 1e-3
    missing = run_armctl("jog", CONFIG, "--dz", "-10mm", "--backend", "remote")
    assert_clean_error(missing, 2, "--connect")


def test_a_script_that_forgets_to_close_its_client_still_exits(served: Served) -> None:
    script = client_process(
        "from armctl.remote.client import ArmClient\n"
        "client = ArmClient(sys.argv[1]).connect()\n"
        "client.acquire()\n"
        "print('connected', flush=True)\n",
        served.endpoint,
    )
    script.wait_for("connected")
    code, stderr = script.finish(30.0)
    assert code == 0, stderr
    with ArmClient(served.endpoint) as watcher:  # the lease it left behind goes with the dead-man
        assert wait_until(lambda: watcher.status()["commanded_by"] is None, 30.0)


def test_the_state_is_published_on_the_ros_key_with_rmw_zenoh_attachments(served: Served) -> None:
    from armctl.remote.attachment import Attachment
    from armctl.remote.messages import decode_joint_state

    config = zenoh.Config()
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("connect/endpoints", json.dumps([served.endpoint]))
    samples: list[zenoh.Sample] = []
    with zenoh.open(config) as session:
        subscriber = session.declare_subscriber(served.info["joint_states_key"], samples.append)
        assert wait_until(lambda: len(samples) >= 20, 30.0)
        subscriber.undeclare()
    attachments = [Attachment.decode(s.attachment.to_bytes()) for s in samples[:20]]
    assert all(b.sequence == a.sequence + 1 for a, b in zip(attachments, attachments[1:]))
    assert len({a.gid for a in attachments}) == 1
    state = decode_joint_state(samples[0].payload.to_bytes())
    assert state.names == (*ARM.joint_names, "gripper")
    assert abs(state.stamp_ns - attachments[0].timestamp_ns) == 0


def test_a_remote_jog_ends_within_1_mm_and_matches_the_local_jog(client: ArmClient) -> None:
    _home(client)
    client.acquire()
    start = client.state().q
    done = client.jog(relative=[0.03, 0.0, -0.02])
    assert done["status"] == "done" and done["pos_err_m"] <= 1e-3
    with MujocoBackend(ARM) as twin:
        twin.place(start)
        local = Controller(twin)
        goal, mask = relative_goal(ARM, local.pose(), [0.03, 0.0, -0.02], np.zeros(3))
        local.move_to(goal, mask=mask)
    assert np.allclose(done["q"], local.q, atol=math.radians(0.1))
    assert np.linalg.norm(np.array(done["xyz"]) - local.pose()[:3, 3]) < 0.5e-3
    measured = ARM.fk(client.state().q)[:3, 3]
    assert np.linalg.norm(measured - goal[:3, 3]) <= 1e-3
    client.release()


@pytest.mark.parametrize("cdr", [False, True], ids=["json", "cdr"])
def test_a_remote_replay_round_trip_is_within_1_degree(client: ArmClient, cdr: bool) -> None:
    client.acquire()
    q0 = client.state().q
    t = np.arange(151) * 0.01
    s = 0.5 * (1 - np.cos(np.pi * t / t[-1]))
    q = q0 + np.outer(s, [0.3, -0.1, 0.15, 0.0, 0.2, 0.0])
    done = client.send_trajectory(Trajectory(t, q), cdr=cdr)
    assert done["end_error_rad"] < math.radians(1.0)
    assert np.max(np.abs(client.state().q - q[-1])) < math.radians(1.0)
    back = client.send_trajectory(Trajectory(t, q[::-1]), cdr=cdr)
    assert back["end_error_rad"] < math.radians(1.0)
    client.release()


def test_remote_backend_lets_a_local_controller_drive_the_served_arm(served: Served, client: ArmClient) -> None:
    _home(client)
    with RemoteBackend(ARM, served.endpoint, client_name="remote-backend") as backend:
        controller = Controller(backend)
        assert client.status()["commanded_by"] == "remote-backend"
        stamps = []
        for _ in range(5):  # every read is a new measurement, as from servos (a recorder needs that)
            backend.read_positions()
            stamps.append(backend.measured_at)
        assert np.all(np.diff(stamps) > 0)
        goal, mask = relative_goal(ARM, controller.pose(), [-0.03, 0.0, 0.02], np.zeros(3))
        controller.move_to(goal, mask=mask)
        error = np.linalg.norm(ARM.fk(controller.q)[:3, 3] - goal[:3, 3])
    assert error <= 1e-3
    assert wait_until(lambda: client.status()["commanded_by"] is None, 10.0)


def test_two_clients_one_commanding_one_watching(served: Served) -> None:
    with (
        ArmClient(served.endpoint, client_name="commander") as a,
        ArmClient(served.endpoint, client_name="watcher") as b,
    ):
        a.acquire()
        with pytest.raises(RemoteError) as taken:
            b.acquire()
        assert taken.value.kind == "lease" and "commander" in str(taken.value)
        with pytest.raises(RemoteError) as refused:
            b.jog(relative=[0.0, 0.0, 0.01])
        assert refused.value.kind == "lease"
        assert b.status()["commanded_by"] == "commander"
        results: list[dict] = []
        mover = threading.Thread(target=lambda: results.append(a.jog(relative=[0.0, 0.0, 0.03])))
        watched = [b.state().q]
        mover.start()
        while mover.is_alive():
            watched.append(b.state().q)
            time.sleep(0.01)
        mover.join()
        watched.append(b.state().q)
        assert results and results[0]["pos_err_m"] <= 1e-3
        assert len({tuple(np.round(q, 4)) for q in watched}) > 5  # the watcher saw the motion ...
        assert wait_until(lambda: np.allclose(b.state().q, results[0]["q"], atol=math.radians(0.1)), 10.0)
        a.release()
        b.acquire()  # ... and may command once the lease is free
        b.jog(relative=[0.0, 0.0, -0.03])
        b.release()


def test_served_on_sim_bus_a_remote_jog_moves_the_emulated_servos_within_1_mm() -> None:
    bus, port = sim_bus()
    try:
        server = serve("--backend", "dynamixel", "--port", port, "--deadman", DEADMAN)
        try:
            with ArmClient(server.endpoint) as client:
                assert client.status()["backend"] == "dynamixel"
                assert wait_until(lambda: _at_rest(client), 30.0)  # the bus's twin may still be settling
                client.acquire()
                start = ARM.fk(client.state().q)
                done = client.jog(relative=[0.03, 0.0, 0.05])  # (the bus's twin starts resting low: move up)
                goal = start[:3, 3] + [0.03, 0.0, 0.05]
                assert done["pos_err_m"] <= 1e-3

                def miss() -> float:  # read from the servos (the latest sample may be a few ticks old)
                    return float(np.linalg.norm(ARM.fk(client.state().q)[:3, 3] - goal))

                assert wait_until(lambda: miss() <= 1e-3, 10.0), f"{miss() * 1000:.2f} mm from the goal"
                client.release()
        except RemoteError as exc:
            _skip_if_the_bus_was_starved(exc, server)
            raise
        finally:
            code = server.stop()
        fault = "".join(server.stderr)
        if "backend fault" in fault:
            _skip_if_the_bus_was_starved(RemoteError(fault), server)
        assert code == 0, fault
    finally:
        bus.terminate()
        bus.wait(30)


def _at_rest(client: ArmClient) -> bool:
    before = client.state().q
    time.sleep(0.3)
    return bool(np.max(np.abs(client.state().q - before)) < math.radians(0.01))


def _skip_if_the_bus_was_starved(exc: Exception, server: Served) -> None:
    """The Dynamixel backend holds the bus to real-time limits (Bus Watchdog 100 ms, answer timeouts); a machine
    too loaded to keep them makes it stop the servos, as it must. That is the machine, not the service."""
    text = f"{exc} {''.join(server.stderr)}"
    if "Bus Watchdog" in text or "no answer" in text:
        pytest.skip(f"the machine stalled the emulated bus past its real-time limits: {str(exc)[:160]}")


STREAMER = """
import time
from armctl.remote.client import ArmClient
client = ArmClient(sys.argv[1], client_name="streamer").connect()
client.acquire()
q = client.state().q
start, k = time.monotonic(), 0
while True:
    k += 1
    target = q.copy()
    target[0] += 0.3 * k * 0.01
    client.stream(target, t=k * 0.01, wait=False)
    if k == 30:
        print("streaming", flush=True)
    time.sleep(max(0.0, start + k * 0.01 - time.monotonic()))
"""


def test_a_commanding_client_killed_mid_stream_makes_the_arm_brake_and_hold(served: Served, client: ArmClient) -> None:
    waist0 = client.state().q[0]
    streamer = client_process(STREAMER, served.endpoint)
    try:
        streamer.wait_for("streaming")
        assert wait_until(lambda: client.state().q[0] > waist0 + 0.02, 30.0)  # moving, at 0.3 rad/s
        assert client.status()["commanded_by"] == "streamer"
    finally:
        streamer.kill()
    waist_at_kill = client.state().q[0]
    assert wait_until(lambda: client.status()["commanded_by"] is None, 30.0)  # the dead-man dropped it

    assert wait_until(lambda: _at_rest(client), 30.0, interval=0.0)
    held = client.state().q
    time.sleep(0.5)
    assert np.max(np.abs(client.state().q - held)) < math.radians(0.01)  # holds
    assert not client.status()["moving"]
    # it stopped soon after the stream did: at most the stream's last targets and a braking distance further
    assert -0.01 < held[0] - waist_at_kill < 0.2
    client.acquire()
    client.jog(named="home")
    client.release()


MOVER = """
import numpy as np
from armctl.model.arm_file import load_arm
from armctl.motion.controller import Controller
from armctl.motion.planning import relative_goal
from armctl.remote.backend import RemoteBackend
arm = load_arm(sys.argv[2])
with RemoteBackend(arm, sys.argv[1], client_name="mover") as backend:
    controller = Controller(backend)
    goal, mask = relative_goal(arm, controller.pose(), [0.0, 0.0, -0.1], np.zeros(3))
    plan = controller.plan_move(goal, mask=mask, duration=30.0)  # slow: it is still moving when the server dies
    print("moving", flush=True)
    controller.follow(plan)
print("finished", flush=True)
"""


def test_the_server_killed_mid_motion_makes_the_client_fail_with_server_lost() -> None:
    server = serve("--deadman", DEADMAN)
    mover = client_process(MOVER, server.endpoint, CONFIG)
    try:
        with ArmClient(server.endpoint, client_name="watcher") as watcher:
            mover.wait_for("moving")
            q0 = watcher.state().q
            assert wait_until(lambda: np.max(np.abs(watcher.state().q - q0)) > math.radians(0.2), 30.0)
            server.kill()
            with pytest.raises(ServerLost):
                wait_until(lambda: watcher.state() is None, 30.0)
        code, stderr = mover.finish(60.0)
    finally:
        mover.kill()
        server.kill()
    assert code == 1, stderr
    assert stderr.startswith("ServerLost: ") and "Traceback" not in stderr


def _raw(session: zenoh.Session, key: str, payload: bytes, encoding: str, token: str | None) -> list[dict]:
    selector = zenoh.Selector(key, {"lease": token}) if token else key
    return [
        json.loads((r.ok or r.err).payload.to_bytes())
        for r in session.get(
            selector,
            payload=payload,
            encoding=encoding,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=10.0,
        )
    ]


def _malformed(rng: np.random.Generator, n: int) -> Iterator[tuple[str, bytes, str]]:
    """``n`` bad (verb, payload, encoding) requests of many kinds."""
    good_cdr = bytearray(encode_joint_trajectory(list(ARM.joint_names), [0.0, 0.5], np.zeros((2, 6))))
    huge_count = bytearray(good_cdr)
    huge_count[-176:-172] = (2**31).to_bytes(4, "little")
    kinds = [
        lambda: (
            str(rng.choice(["jog", "stream", "gripper", "torque", "lease"])),
            rng.bytes(int(rng.integers(0, 300))),
            "application/json",
        ),
        lambda: ("trajectory", b"\x00\x01\x00\x00" + rng.bytes(int(rng.integers(0, 400))), "application/cdr"),
        lambda: ("trajectory", bytes(huge_count), "application/cdr"),
        lambda: ("stream", b'{"t": 1.0, "q": [NaN, 0, 0, 0, 0, 0]}', "application/json"),
        lambda: ("stream", json.dumps({"t": 1.0, "q": [0.0] * 5}).encode(), "application/json"),
        lambda: ("stream", json.dumps({"t": -5, "q": [0.0] * 6}).encode(), "application/json"),
        lambda: ("jog", json.dumps({"to": "over there"}).encode(), "application/json"),
        lambda: ("jog", json.dumps({"to": [0, 0, 1e300]}).encode(), "application/json"),
        lambda: ("jog", b"[" * 20_000 + b"]" * 20_000, "application/json"),
        lambda: ("jog", b" " * (MAX_JSON_BYTES + 1), "application/json"),
        lambda: ("gripper", json.dumps({"target": 1e9}).encode(), "application/json"),
        lambda: (
            "trajectory",
            json.dumps({"joint_names": ["x"] * 3, "t": [0], "positions": [[0]]}).encode(),
            "application/json",
        ),
        lambda: ("trajectory", b"0" * (MAX_TRAJECTORY_BYTES + 1), "application/json"),
    ]
    for i in range(n):
        yield kinds[i % len(kinds)]()


def test_1000_malformed_or_oversized_requests_are_refused_and_the_server_keeps_serving(
    served: Served, client: ArmClient
) -> None:
    client.acquire()
    token = client._lease
    session = client._session
    q0 = client.state().q
    rng = np.random.default_rng(0)
    keys = client.keys

    def send(batch: Iterator[tuple[str, bytes, str]]) -> None:
        for verb, payload, encoding in batch:
            replies = _raw(session, keys.command(verb), payload, encoding, token)
            assert len(replies) == 1 and replies[0]["status"] == "refused", (verb, replies)
            assert replies[0]["kind"] in ("bad_request", "trajectory"), replies[0]
            client._heartbeat_pub.put(token)

    send(_malformed(rng, 100))  # warm-up: the first of each kind may allocate caches
    rss_before = served.rss_kb()
    send(_malformed(rng, 1000))
    for verb in ("jog", "stream", "trajectory"):  # and a foreign lease token is refused as such
        replies = _raw(session, keys.command(verb), b"{}", "application/json", "forged")
        assert replies[0]["status"] == "refused" and replies[0]["kind"] == "lease"
    growth_mb = (served.rss_kb() - rss_before) / 1024
    assert growth_mb < 20, f"server memory grew {growth_mb:.1f} MB over 1000 bad requests"
    assert np.max(np.abs(client.state().q - q0)) < math.radians(0.01)  # nothing moved
    done = client.jog(relative=[0.0, 0.0, 0.01])  # still serving
    assert done["pos_err_m"] <= 1e-3
    client.jog(relative=[0.0, 0.0, -0.01])
    client.release()
