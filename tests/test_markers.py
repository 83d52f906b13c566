"""Seeing the robot walk: /biped/markers in every log, and the report's animation."""
from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from biped_core.mcaplog import read_log
from biped_core.model import BipedModel
from biped_core.world import WorldPlacement, body_points

from conftest import ROOT

pytestmark = pytest.mark.ros
TOPIC = "/biped/markers"


def stamp(msg) -> float:
    """A message's stamp; a MarkerArray's is its first marker's."""
    h = msg.markers[0].header if hasattr(msg, "markers") else msg.header
    return h.stamp.sec + 1e-9 * h.stamp.nanosec


def by_ns(msg, ns: str) -> list:
    return [m for m in msg.markers if m.ns == ns]


@pytest.fixture(scope="module")
def log(demo_runs):
    return demo_runs[0] / "run.mcap"


def test_markers_decode_with_three_readers(log):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = [d for _s, _c, _m, d in reader.iter_decoded_messages(topics=[TOPIC])]
        schema = next(s for s in reader.get_summary().schemas.values()
                      if s.name == "visualization_msgs/msg/MarkerArray")
    assert decoded and schema.encoding == "ros2msg"
    from pathlib import Path

    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with AnyReader([Path(log)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        cons = [c for c in r.connections if c.topic == TOPIC]
        assert cons and cons[0].msgtype == "visualization_msgs/msg/MarkerArray"
        independent = [r.deserialize(raw, c.msgtype) for c, _t, raw in r.messages(cons)]
    ours = [m.msg for m in read_log(log).topic(TOPIC)]
    assert len(decoded) == len(independent) == len(ours)
    a, b = decoded[-1].markers[0], independent[-1].markers[0]
    assert (a.ns, a.id, a.type) == (b.ns, b.id, b.type)
    sim = [m.msg for m in read_log(log).topic("/biped/impact")]
    seconds = stamp(sim[-1]) - stamp(sim[0])
    assert len(ours) / seconds >= 20.0
    # logged at simulated time: each message's log time is its first marker's stamp
    for m in read_log(log).topic(TOPIC):
        assert m.log_time == round(stamp(m.msg) * 1e9)


def test_footprints_walk_forward_a_step_at_a_time_on_alternate_sides(log):
    msgs = [m.msg for m in read_log(log).topic(TOPIC)]
    impacts = [m.msg for m in read_log(log).topic("/biped/impact")]
    assert any(by_ns(m, "links") for m in msgs)
    last = max(msgs, key=lambda m: len(by_ns(m, "footprints")))
    fps = sorted(by_ns(last, "footprints"), key=lambda m: m.id)
    assert len(fps) >= len(impacts) - 2
    pos = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in fps])
    assert np.all(np.abs(pos[:, 2]) < 1e-3)
    assert [m.id for m in fps] == list(range(1, len(fps) + 1))
    # Each footprint is a step length ahead of the last one of the same foot, half of it
    # ahead of the other foot's, and on the other side of the walking line.
    step_lengths = np.linalg.norm(pos[2:, :2] - pos[:-2, :2], axis=1) / 2
    assert np.all((0.08 <= step_lengths) & (step_lengths <= 0.26)), step_lengths
    assert np.all(np.diff(pos[:, 0]) > 0.04)
    side = np.sign(pos[1:, 1] - pos[:-1, 1])
    assert np.all(side[1:] == -side[:-1])


def test_the_footprints_an_impact_repeats_are_bounded_and_the_log_has_them_all(tmp_path):
    """A long walk's impact markers do not grow with it (footprints_kept: the latest ones);
    the log still holds every step's footprint."""
    from biped_interfaces.msg import SimStatus
    from biped_interfaces.srv import ResetSimulation

    import rosutil
    with rosutil.running_system(tmp_path, {"biped_sim_node": {
            "autostart": False, "max_steps": 8, "footprints_kept": 3}}) as (_system, c):
        assert c.call("reset", ResetSimulation.Request(gait="gait1"), 30).success
        assert rosutil.spin_until(c, lambda: c.sim_status is not None and
                                  c.sim_status.status == SimStatus.STEP_LIMIT, 60)
    msgs = [m.msg for m in read_log(tmp_path / "run.mcap").topic(TOPIC)]
    counts = [len(by_ns(m, "footprints")) for m in msgs if by_ns(m, "footprints")]
    assert max(counts) == 3 and len(counts) == 9          # the reset and 8 impacts
    assert sorted({f.id for m in msgs for f in by_ns(m, "footprints")}) == list(range(1, 10))
    world = WorldPlacement(keep=3)
    for _ in range(5):
        world.impact(np.array([0.15, 0.17, 0.0]), 0.0)
    assert [f.step for f in world.footprints] == [4, 5, 6]


def test_at_each_impact_the_swing_foot_marker_is_where_the_model_puts_it(log, params):
    lg = read_log(log)
    msgs = [m.msg for m in lg.topic(TOPIC)]
    impacts = [m.msg for m in lg.topic("/biped/impact") if m.msg.step_index > 0]
    model = BipedModel(params.robot)
    world = WorldPlacement()
    by_time = {round(stamp(m), 9): m for m in msgs if by_ns(m, "footprints")}
    checked = 0
    for ev in impacts:
        x = np.asarray(ev.pre_impact_state)
        expected = world.to_world(body_points(model, x)["foot_sw"])
        imp = model.impact(x)
        world.impact(imp.swing_foot, imp.swing_yaw)
        m = by_time.get(round(stamp(ev), 9))
        assert m is not None, ev.step_index
        swing = next(f for f in by_ns(m, "feet") if f.id == 1)
        got = np.array([swing.pose.position.x, swing.pose.position.y, swing.pose.position.z])
        assert abs(got[2]) < 1e-6
        assert np.max(np.abs(got - expected)) < 1e-6
        checked += 1
    assert checked == len(impacts) == 20


def test_the_report_animates_the_walk(demo_runs):
    from PIL import Image
    out = demo_runs[0] / "report"
    with Image.open(out / "walk.gif") as gif:
        assert gif.n_frames >= 50
        frames = []
        for k in (0, gif.n_frames // 2, gif.n_frames - 1):
            gif.seek(k)
            frames.append(np.asarray(gif.convert("L"), dtype=float))
    # The robot moves over the drawn-once scene: frames differ, and each has a robot in it
    # (dark link pixels) on the light background.
    assert np.abs(frames[0] - frames[1]).mean() > 0.1 and np.abs(frames[1] - frames[2]).mean() > 0.1
    assert all((f < 100).sum() > 200 for f in frames)
    with Image.open(out / "footprints.png") as png:
        assert png.size[0] > 200
    summary = json.loads((out / "summary.json").read_text())
    assert summary["walk_gif_frames"] >= 50


def _near(img: np.ndarray, pixel: tuple[float, float], colour: str, radius: int = 3) -> int:
    """How many pixels within ``radius`` of ``pixel`` (column, row) have ``colour`` (the
    nearest of the figure's marker colours, and within a quantization's reach of it)."""
    from matplotlib.colors import to_rgb
    col, row = (int(round(v)) for v in pixel)
    win = img[max(row - radius, 0):row + radius + 1, max(col - radius, 0):col + radius + 1]
    ref = np.array(to_rgb(colour)) * 255
    return int((np.linalg.norm(win - ref, axis=-1) < 45).sum())


def test_every_frame_of_the_animation_shows_the_robot_where_the_model_puts_it(demo_runs,
                                                                               params):
    """walk.gif has one frame per 1/FPS s of the run, every step of the run is in some frame,
    and in every frame the stance foot, the swing foot and the torso are drawn at the pixels
    where the logged state, the model and the world placement put them."""
    from PIL import Image

    from biped_core.animation import FPS, Ticks, WalkView, frame_ticks
    from biped_core.report import FIGURE_TICKS, REPORT_TOPICS, last_run, walk_of_run
    states = Ticks.states()
    lg = read_log(demo_runs[0] / "run.mcap", topics=REPORT_TOPICS,
                  slim={"/biped/state": states.add})
    run = last_run(lg)
    model, walk = walk_of_run(lg, run, states.of_run(run, FIGURE_TICKS), params)
    frames = frame_ticks(walk)
    assert len(frames) == int(np.ceil((walk.t[-1] - walk.t[0]) * FPS - 1e-9))
    assert set(walk.steps[frames]) == set(walk.steps)          # every step is shown
    view = WalkView(model, walk)
    elsewhere = 0                   # the swing foot found where it is 0.3 s later
    with Image.open(demo_runs[0] / "report" / "walk.gif") as gif:
        assert gif.n_frames == len(frames)
        for k, i in enumerate(frames):
            gif.seek(k)
            img = np.asarray(gif.convert("RGB"), dtype=float)
            pts = view.points(i)
            for name, colour in (("foot_st", view.STANCE_FOOT), ("foot_sw", view.SWING_FOOT),
                                 ("torso", view.MASS)):
                assert _near(img, view.pixel(pts[name]), colour) >= 3, (k, name)
            later = view.points(frames[min(k + 3, len(frames) - 1)])["foot_sw"]
            elsewhere += _near(img, view.pixel(later), view.SWING_FOOT) >= 3
    view.close()
    # The check tells frames apart: a frame's swing foot is mostly not where it is later.
    assert elsewhere < len(frames) // 2, (elsewhere, len(frames))


def test_the_robot_markers_refilled_in_place_are_the_ones_built_afresh(params, library):
    """The simulator publishes one MarkerArray for the walking robot, moved in place
    (``markers.refill``): as sent, field for field what building it again at each state
    gives. (Both compared decoded: the CDR's padding bytes are not defined.)"""
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import MarkerArray

    from biped_bringup import markers as M
    from biped_bringup.topics import to_stamp

    class Pub:
        def publish(self, msg):
            self.sent = serialize_message(msg)
    model, pub = BipedModel(params.robot), Pub()
    robot = M.RobotMarkers(pub, model, 3)
    g = library.gait("gait1")
    states = [g.x_plus, g.x_star, 0.5 * (g.x_plus + g.x_star)]
    for k, x in enumerate(states):
        if k == 2:
            robot.world.impact(np.array([0.15, 0.17, 0.0]), 0.1)   # the world moves on
        robot.label = f"gait1 {k}"
        robot.robot(x, to_stamp(0.1 * k), k + 1)
        fresh = M.array(M.robot(to_stamp(0.1 * k), robot.world, body_points(model, x),
                                f"gait1 {k}  step {k + 1}"))
        assert deserialize_message(pub.sent, MarkerArray) == \
            deserialize_message(serialize_message(fresh), MarkerArray)
    assert len(set(map(tuple, states))) == 3


def test_the_foxglove_layout_shows_the_markers():
    layout = json.loads((ROOT / "docs" / "foxglove_layout.json").read_text())
    text = json.dumps(layout)
    assert "/biped/markers" in text and "/biped/torque_command" in text
    assert "/biped/gait_status" in text
    assert set(layout) >= {"configById", "layout"}


def test_a_report_from_the_command_line_writes_the_animation(log, tmp_path):
    proc = subprocess.run(["biped", "report", str(log), "--out", str(tmp_path), "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "walk.gif").stat().st_size > 10_000


def free_port() -> int:
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_live_view_serves_the_markers_to_a_foxglove_client(tmp_path):
    """--foxglove PORT: a Foxglove WebSocket client finds a channel for every recorded topic
    advertised, subscribes to /biped/markers and gets MarkerArrays, as CDR with the log's
    ros2msg schema."""
    import struct
    import time

    import websocket
    from rclpy.serialization import deserialize_message
    from visualization_msgs.msg import MarkerArray

    import rosutil
    robot = {"links", "masses", "feet"}
    port = free_port()
    scenario = tmp_path / "walk.yaml"
    scenario.write_text("gait: gait1\nsteps: 1000\n")     # stopped below, once served
    out = tmp_path / "run"
    proc = rosutil.start_launcher(out, "--scenario", str(scenario), "--foxglove", str(port))
    try:
        deadline, ws = time.monotonic() + 60.0, None
        while ws is None and time.monotonic() < deadline and proc.poll() is None:
            try:
                ws = websocket.create_connection(f"ws://127.0.0.1:{port}", timeout=5,
                                                 subprotocols=["foxglove.sdk.v1"])
            except OSError:
                time.sleep(0.2)
        assert ws is not None, (tmp_path / "run.log").read_text()
        channel, got, advertised = None, None, set()
        while got is None and time.monotonic() < deadline:
            try:
                frame = ws.recv()
            except websocket.WebSocketTimeoutException:   # a loaded machine: wait on
                continue
            if isinstance(frame, str):
                op = json.loads(frame)
                for ch in op.get("channels", []) if op["op"] == "advertise" else []:
                    advertised.add(ch["topic"])
                    if ch["topic"] == TOPIC:
                        channel = ch
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": 7, "channelId": ch["id"]}]}))
            elif frame[0] == 1 and struct.unpack_from("<I", frame, 1)[0] == 7:
                served = deserialize_message(bytes(frame[13:]), MarkerArray)
                if {m.ns for m in served.markers} >= robot:    # not the ground's alone
                    got = served
        ws.close()
    finally:
        proc.send_signal(2)
        proc.wait(timeout=60)
    assert proc.returncode in (0, 130), (tmp_path / "run.log").read_text()
    from biped_bringup import topics as T
    assert advertised == {t.name for t in T.ALL_TOPICS}
    assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg"
    assert channel["schemaName"] == "visualization_msgs/msg/MarkerArray"
    assert got is not None, "no MarkerArray of the robot was served"
    assert "Traceback" not in (out / "logs" / "biped_recorder.log").read_text()
    assert not rosutil.no_leftover_processes()


def test_the_live_view_needs_a_free_port_and_the_recorder(tmp_path):
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        taken = s.getsockname()[1]
        for extra, fragment in (([str(taken)], "in use"), (["0"], "1..65535"),
                                ([str(taken + 1), "--no-record"], "--no-record")):
            r = subprocess.run(["biped-ros", "launch", "--out", str(tmp_path / "r"),
                                "--foxglove", *extra], capture_output=True, text=True,
                               timeout=60)
            assert r.returncode == 2 and fragment in r.stderr, r.stderr
            assert "Traceback" not in r.stderr and not (tmp_path / "r").exists()


def test_a_log_is_read_through_keeping_only_what_is_asked(log):
    """The launcher's log check keeps nothing; the report keeps the 1 kHz topics as columns
    equal to the decoded messages."""
    from biped_core.animation import Ticks
    full = read_log(log)
    none = read_log(log, decode=False, topics=())
    assert none.messages == [] and none.complete and none.counts() == full.counts()
    ticks = Ticks.states()
    lg = read_log(log, topics=("/biped/state",), slim={"/biped/state": ticks.add})
    cols = ticks.of_run(None)
    states = [m.msg for m in full.topic("/biped/state")]
    assert lg.messages == [] and len(cols) == len(states) > 1000
    assert np.array_equal(cols.values, [list(s.q) + list(s.dq) for s in states])
    assert np.array_equal(cols.steps, [s.step_index for s in states])
    assert np.array_equal(cols.t, [stamp(s) for s in states])


def test_a_long_runs_figures_draw_a_bounded_number_of_its_ticks():
    """Ticks.of_run(run, at_most): every n-th tick of the run, in stamp order, n the smallest
    stride that keeps at most ``at_most``; a short run is kept whole."""
    from types import SimpleNamespace

    from biped_core.animation import Ticks
    ticks = Ticks.torques()
    for i in reversed(range(10_000)):           # out of order, two runs interleaved
        for run in (1, 2):
            stamp = SimpleNamespace(sec=i // 1000, nanosec=(i % 1000) * 1_000_000)
            ticks.add(SimpleNamespace(header=SimpleNamespace(stamp=stamp), run_id=run,
                                      step_index=i // 300, effort=[float(i)] * 6))
    whole = ticks.of_run(1)
    assert len(whole) == 10_000 and np.all(np.diff(whole.t) > 0)
    some = ticks.of_run(1, at_most=3000)
    assert len(some) == 2500 and np.array_equal(some.values[:, 0], np.arange(0, 10_000, 4))
    assert len(ticks.of_run(2, at_most=20_000)) == 10_000
