"""An idle tab costs the server nothing (issue 37): a result's 3D replay plays once and rests on its
last pose, a hidden page (the page script's visibility report) stops it, and nothing is sent while
it rests. Counted on the messages viser queues for the page, not on the app's own counters."""
import asyncio
import threading
import time

import msgspec
from deadlines import DEADLINE, wait

POSES = ("SetPositionMessage", "SetOrientationMessage")


class Poses:
    """Counts the pose messages the server queues for its pages (the 3D replay's frames)."""

    def __init__(self, server):
        self.count = 0
        sock = server._websock_server
        queue = sock.queue_message

        def counted(message):
            if type(message).__name__ in POSES:
                self.count += 1
            return queue(message)

        sock.queue_message = counted

    def over(self, seconds: float) -> int:
        start = self.count
        time.sleep(seconds)
        return self.count - start


def near_the_end(session) -> None:
    """Skip the replay to 0.3 s before the run's end (as the time control would)."""
    session.playback.t = session.result.t_end - 0.3


def test_a_finished_replay_rests_and_sends_nothing(session):
    """Fails on the looping replay of before issue 37: it went back to t = 0 and replayed for ever."""
    poses = Poses(session.target)
    assert poses.over(0.5) > 0  # the new result plays
    near_the_end(session)
    time.sleep(1.0)  # past its end
    frames = session.playback.frames
    assert poses.over(1.5) == 0
    assert session.playback.frames == frames
    assert abs(session.playback.time.value - session.result.t_end) < 0.02  # it rests on the last pose


def test_play_and_from_the_start_replay_it_again(session):
    poses = Poses(session.target)
    near_the_end(session)
    time.sleep(1.0)
    assert poses.over(0.5) == 0
    session.playback._button("▶")  # at the end, ▶ plays from the start
    assert poses.over(0.5) > 0
    session.playback._button("❚❚")
    time.sleep(0.1)
    assert poses.over(0.5) == 0
    session.playback._button("⟲")
    assert poses.over(0.5) > 0


def test_a_hidden_page_stops_its_replay_and_goes_on_when_shown(session):
    poses = Poses(session.target)
    session.set_hidden(True)
    time.sleep(0.1)
    t = session.playback.t
    assert poses.over(1.0) == 0
    session.set_hidden(False)
    assert poses.over(0.5) > 0
    assert session.playback.t < t + 1.0  # on from where it was, not from where the clock says


def test_a_pages_visibility_report_reaches_its_tab():
    """Over a real websocket, as the page script sends it (app.ui.web.page): the tab's replay stops."""
    from serving import camera_message, subprotocol
    from websockets.asyncio.client import connect

    from app.ui.server.app import App
    from app.ui.web.page import visibility_message

    app = App(port=0)
    url = app.url.replace("http://", "ws://")
    report = threading.Event()  # send "hidden"
    done = threading.Event()

    async def tab():
        async with connect(url, subprotocols=[subprotocol()], open_timeout=DEADLINE, max_size=None) as ws:
            await ws.send(camera_message())

            async def read():
                async for _ in ws:
                    pass

            reader = asyncio.create_task(read())
            while not report.is_set():
                await asyncio.sleep(0.05)
            await ws.send(msgspec.msgpack.encode(visibility_message(True)))
            while not done.is_set():
                await asyncio.sleep(0.05)
            reader.cancel()

    client = threading.Thread(target=lambda: asyncio.run(tab()), daemon=True)
    client.start()
    try:
        assert wait(lambda: len(app.sessions) == 1)
        session = next(iter(app.sessions.values()))
        assert session.wait_idle(DEADLINE) and not session.playback.hidden
        report.set()
        assert wait(lambda: session.playback.hidden and session.live.hidden)
    finally:
        done.set()
        client.join(10)
        app.stop()
