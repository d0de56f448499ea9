"""The console's server in process: access rules, the REST API, frames, drop-oldest queues."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest
from starlette.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from evoctl.console.channel import Channel
from evoctl.console.hub import ClientQueue, Hub, envelope
from evoctl.console.server import create_app, is_loopback

TOKEN = "0123456789abcdef" * 3
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture
def client(fake_run):
    app = create_app(Hub(fake_run.channel), TOKEN, pump_interval=0.01)
    with TestClient(app) as c:
        yield c


def _wait_status(client, pred, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        s = client.get("/api/status", headers=AUTH).json()
        if pred(s):
            return s
        time.sleep(0.02)
    raise AssertionError(f"status never satisfied the condition: {s}")


def test_every_request_needs_the_token(client):
    for path in ("/", "/api/status", "/openapi.json", "/static/uPlot.iife.min.js"):
        assert client.get(path).status_code == 401
        assert client.get(path, params={"token": TOKEN[:-1] + "0"}).status_code == 401
        assert client.get(path, headers={"Authorization": "Bearer nope"}).status_code == 401
        assert client.get(path, params={"token": TOKEN}).status_code == 200
        assert client.get(path, headers=AUTH).status_code == 200
    r = client.post("/api/command", json={"action": "halt"})
    assert r.status_code == 401


def test_the_websocket_needs_the_token_and_its_own_origin(client):
    with pytest.raises(WebSocketDisconnect):
        with client.websocket_connect("/ws") as ws:
            ws.receive_text()
    with pytest.raises(WebSocketDisconnect):
        hostile = {"origin": "http://evil.example"}
        with client.websocket_connect(f"/ws?token={TOKEN}", headers=hostile) as ws:
            ws.receive_text()
    with client.websocket_connect(
        f"/ws?token={TOKEN}", headers={"origin": "http://testserver"}
    ) as ws:
        init = ws.receive_json()
        assert init["op"] == "init" and init["live"]
        frame = ws.receive_json()
        assert frame["op"] == "frame"


def test_a_cross_site_post_is_refused(client):
    r = client.post(
        "/api/command", json={"action": "halt"}, headers={**AUTH, "origin": "http://evil.example"}
    )
    assert r.status_code == 403


def test_status_setpoint_and_refusals(client, fake_run):
    s = _wait_status(client, lambda s: s["t"] is not None)
    for key in (
        "t",
        "pitch_deg",
        "yaw_deg",
        "pitch_ref_deg",
        "yaw_ref_deg",
        "model",
        "gains",
        "evolving",
    ):
        assert key in s
    r = client.post("/api/setpoint", json={"pitch_deg": 4.0}, headers=AUTH)
    assert r.status_code == 200 and r.json()["ok"], r.text
    _wait_status(client, lambda s: abs(s["pitch_ref_deg"] - 4.0) < 1e-9)
    r = client.post("/api/setpoint", json={"pitch_deg": 39.0}, headers=AUTH)
    assert r.status_code == 409 and "stops" in r.json()["reason"]
    r = client.post("/api/setpoint", json={"pitch_deg": "high"}, headers=AUTH)
    assert r.status_code == 422
    r = client.post("/api/command", json={"action": "launch"}, headers=AUTH)
    assert r.status_code == 422
    r = client.post("/api/setpoint", json={"roll_deg": 1}, headers=AUTH)
    assert r.status_code == 422


def test_estop_latches_until_armed(client):
    _wait_status(client, lambda s: s["t"] is not None)
    assert client.post("/api/command", json={"action": "estop"}, headers=AUTH).json()["ok"]
    _wait_status(client, lambda s: s["estop"] is True)
    _wait_status(client, lambda s: s["v_pitch"] == 0.0)
    r = client.post("/api/command", json={"action": "halt"}, headers=AUTH)
    assert r.status_code == 409 and "arm first" in r.json()["reason"]
    assert client.post("/api/command", json={"action": "arm"}, headers=AUTH).json()["ok"]
    _wait_status(client, lambda s: s["estop"] is False and s["v_pitch"] == 10.0)
    events = client.get("/api/events", headers=AUTH).json()
    ops = [e for e in events if e["kind"] == "operator"]
    assert [e["source"] for e in ops] == ["operator"] * len(ops) and len(ops) == 3


def test_the_budget_is_validated_applied_and_shown(client):
    s = _wait_status(client, lambda s: s["budget"] is not None)
    assert s["budget"]["ident_generations"] == 5 and s["budget"]["tune_generations"] == 20
    r = client.post("/api/budget", json={"scale": 0.5}, headers=AUTH)
    assert r.status_code == 200, r.text
    assert r.json()["applied"] == {"ident_generations": 2, "tune_generations": 10, "scale": 0.5}
    s = _wait_status(client, lambda s: s["budget"]["ident_generations"] == 2)
    assert s["budget"]["tune_generations"] == 10 and s["budget"]["scale"] == 0.5
    r = client.post("/api/budget", json={"tune_generations": 40}, headers=AUTH)
    assert r.json()["applied"] == {"ident_generations": 2, "tune_generations": 40}
    _wait_status(client, lambda s: s["budget"]["tune_generations"] == 40)
    for body, why in (
        ({"scale": 20.0}, "outside"),
        ({"ident_generations": 51}, "outside"),
        ({"scale": 1.0, "tune_generations": 3}, "not both"),
        ({}, "needs scale"),
    ):
        r = client.post("/api/budget", json=body, headers=AUTH)
        assert r.status_code == 409 and why in r.json()["reason"], (body, r.text)
    for body in ({"ident_population": 4}, {"scale": "big"}, {"ident_generations": 2.5}):
        assert client.post("/api/budget", json=body, headers=AUTH).status_code == 422
    events = client.get("/api/events", headers=AUTH).json()
    ops = [e for e in events if e["kind"] == "operator"]
    assert [e["source"] for e in ops] == ["operator"] * 6
    assert (
        "budget"
        in client.get("/openapi.json", headers=AUTH).json()["paths"]["/api/budget"]["post"][
            "operationId"
        ]
    )


def test_view_only_serves_no_commands(fake_run):
    app = create_app(Hub(fake_run.channel, view_only=True), TOKEN)
    with TestClient(app) as c:
        r = c.post("/api/command", json={"action": "estop"}, headers=AUTH)
        assert r.status_code == 403
        assert c.get("/api/status", headers=AUTH).status_code == 200


def test_a_full_client_queue_drops_the_oldest_frame():
    async def go():
        q = ClientQueue(maxsize=4)
        for i in range(10):
            q.put(str(i))
        return [q.q.get_nowait() for _ in range(q.q.qsize())], q.dropped

    frames, dropped = asyncio.run(go())
    assert frames == ["6", "7", "8", "9"] and dropped == 6


def test_a_stalled_browser_does_not_hold_up_the_others(fake_run):
    """A client that never reads keeps a bounded queue; the hub and another client go on."""
    hub = Hub(fake_run.channel)
    app = create_app(hub, TOKEN, pump_interval=0.01)
    with TestClient(app) as c:
        stalled = ClientQueue(maxsize=8)
        hub.clients.add(stalled)  # registered like a browser whose socket never drains
        with c.websocket_connect(f"/ws?token={TOKEN}") as ws:
            ws.receive_json()
            n0 = None
            for _ in range(60):
                f = ws.receive_json()
                n0 = f["n"] if n0 is None else n0
            assert f["n"] > n0  # the live client keeps getting new samples
        assert stalled.q.qsize() == 8 and stalled.dropped > 40


def test_envelope_keeps_spikes_and_halves_the_points():
    rng = np.random.default_rng(3)
    t = np.arange(1000) * 0.001
    y = rng.normal(size=(1000, 2))
    y[537, 0] = 50.0
    t2, y2 = envelope(t, y, 10)
    assert t2.shape == (200,) and y2.shape == (200, 2)
    assert y2[:, 0].max() == 50.0
    for b in range(100):  # an independent check per bucket
        assert y2[2 * b, 1] == y[10 * b : 10 * b + 10, 1].min()
        assert y2[2 * b + 1, 1] == y[10 * b : 10 * b + 10, 1].max()


def test_loopback_names():
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5")


def test_the_channel_never_blocks_its_writer():
    ch = Channel.create(n_slots=16, message_bytes=4096, command_bytes=4096)
    try:
        row = np.zeros(12)
        for i in range(40):
            row[0] = i
            ch.publish_sample(row)
        rows = ch.read_samples()
        # the oldest slot is the next one written: a reader never trusts it
        assert rows[:, 0].tolist() == list(range(25, 40)) and ch.lost_rows == 25
        sent = sum(ch.publish({"op": "event", "pad": "x" * 500}) for _ in range(20))
        assert sent < 20 and ch.dropped_messages == 20 - sent  # dropped, not waited for
        assert len(ch.messages()) == sent
        for i in range(30):  # wrap the ring several times
            assert ch.publish({"i": i, "pad": "y" * 300})
            assert ch.messages() == [{"i": i, "pad": "y" * 300}]
    finally:
        ch.close()
