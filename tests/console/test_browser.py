"""The console page in a real browser (Debian's chromium, headless, driven by Playwright).

One real-time run on the simulated plant with ``--console`` serves every test of this module;
the tests run in file order (the emergency stop comes last).
"""

from __future__ import annotations

import json
import math
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or (
    "/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None
)
pytestmark = [
    pytest.mark.slow,  # a real-time run in a subprocess and a browser, for the whole module
    pytest.mark.skipif(
        CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install chromium)"
    ),
]
sync_api = pytest.importorskip("playwright.sync_api")


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    out = tmp_path_factory.mktemp("console") / "run"
    cmd = [sys.executable, "-m", "evoctl", "run", "--realtime", "--scenario", "takeoff"]
    cmd += ["--duration", "90", "--out", str(out), "--console", "--port", "0", "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    url = None
    deadline = time.monotonic() + 120
    while url is None and time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        if line.startswith("console: "):
            url = line.split()[1]
    if url is None:
        proc.kill()
        pytest.fail("no 'console: URL' line from evoctl run --console")
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True)
        try:
            yield {"url": url, "out": out, "browser": browser, "proc": proc}
        finally:
            browser.close()
            proc.send_signal(signal.SIGINT)  # an orderly end: the learner and console go too
            try:
                proc.wait(60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)


@pytest.fixture(scope="module")
def page(live):
    page = live["browser"].new_page(viewport={"width": 1600, "height": 1150})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(live["url"])
    # Under xdist any test may come first: wait until the run's loop answers (past its start).
    page.wait_for_function(
        "() => window.__console.status && window.__console.status.t > 1", timeout=120_000
    )
    yield page
    assert not errors, errors


def _samples(live, page):
    """The run's samples so far, through the console's API with the page's token."""
    r = page.request.get(live["url"].replace("/?", "/api/samples?") + "&since=0")
    d = r.json()
    return d["columns"], d["rows"]


def test_the_page_needs_the_token(live):
    p = live["browser"].new_page()
    base = live["url"].split("/?")[0]
    r = p.goto(base + "/")
    assert r.status == 401
    r = p.goto(base + "/?token=" + "0" * 48)
    assert r.status == 401
    p.close()


def test_the_charts_receive_data(page):
    page.wait_for_function("() => window.__console.frames > 10", timeout=90_000)
    n = page.evaluate("() => window.__console.frames")
    samples = page.evaluate("() => window.__console.samples")
    page.wait_for_function(f"() => window.__console.frames > {n + 20}", timeout=60_000)
    assert page.evaluate("() => window.__console.samples") > samples
    assert page.locator("#c-pitch canvas").count() == 1
    # every axis says its unit
    labels = page.evaluate("() => window.__console.axes")
    assert all("(" in label and label.endswith(")") for label in labels), labels
    for unit in ("pitch (deg)", "yaw (deg)", "voltage (V)", "error (deg)", "a (1/s)"):
        assert unit in labels


def test_a_set_point_typed_in_the_page_reaches_the_loop(live, page):
    page.wait_for_function(
        "() => window.__console.status && window.__console.status.t > 3", timeout=90_000
    )
    page.fill("#sp-pitch", "4")
    page.fill("#sp-yaw", "")
    page.click("#b-setpoint")
    page.wait_for_function("() => window.__console.lastReply !== null", timeout=30_000)
    reply = page.evaluate("() => window.__console.lastReply")
    assert reply["status"] == 200 and reply["body"]["ok"], reply
    t_applied = reply["body"]["t"]
    cols, rows = _samples(live, page)
    i_t, i_ref = cols.index("t"), cols.index("pitch_ref")
    after = [r[i_ref] for r in rows if r[i_t] > t_applied + 1e-9]
    before = [r[i_ref] for r in rows if r[i_t] <= t_applied]
    assert after and all(math.isclose(math.degrees(v), 4.0) for v in after)
    assert math.isclose(math.degrees(before[-1]), 0.0, abs_tol=1e-9)
    page.wait_for_function(
        "() => window.__console.events.some(e => e.kind === 'operator' && e.source === 'operator')",
        timeout=30_000,
    )
    lines = (live["out"] / "events.jsonl").read_text().splitlines()
    ops = [json.loads(x) for x in lines if '"operator"' in x]
    assert ops and ops[0]["details"]["source"] == "operator"
    assert ops[0]["details"]["applied"]["pitch_ref_deg"] == pytest.approx(4.0)


def test_a_refused_set_point_shows_its_reason(page):
    time.sleep(0.6)  # past the set-point rate limit
    page.fill("#sp-pitch", "39")
    page.click("#b-setpoint")
    page.wait_for_function(
        "() => document.querySelector('#reply').textContent.startsWith('refused')"
    )
    assert "stops" in page.inner_text("#reply")


@pytest.mark.slow  # waits for two instances of a real-time run
def test_a_budget_set_in_the_page_holds_for_the_next_instances(live, page):
    page.wait_for_function(
        "() => window.__console.status && window.__console.status.budget", timeout=30_000
    )
    assert "ident 5 / tune 20 generations" in page.inner_text("#budget")
    page.fill("#budget-scale", "0.4")
    page.click("#b-budget")
    page.wait_for_function(
        "() => window.__console.lastReply && window.__console.lastReply.body.applied"
        " && 'ident_generations' in window.__console.lastReply.body.applied",
        timeout=30_000,
    )
    reply = page.evaluate("() => window.__console.lastReply")
    assert reply["status"] == 200 and reply["body"]["ok"], reply
    t_applied = reply["body"]["t"]
    page.wait_for_function(
        "() => document.querySelector('#budget').textContent.includes('ident 2 / tune 8')",
        timeout=30_000,
    )
    # the next instance that runs on a window after the command has the new budget
    events = live["out"] / "events.jsonl"
    after: list[dict] = []
    deadline = time.monotonic() + 90
    while not after and time.monotonic() < deadline:
        lines = [json.loads(x) for x in events.read_text().splitlines() if x.strip()]
        after = [
            e for e in lines if e["kind"] == "instance" and e["details"]["window"][1] > t_applied
        ]
        time.sleep(0.2)
    assert after, "no instance after the budget command"
    assert after[0]["details"]["generations"]["ident"] == 2
    first = 1 if after[0]["details"]["index"] == 0 else 0  # a fresh GA also rates its start
    assert len(after[0]["details"]["ident_history"]["best"]) == 2 + first
    (op,) = [e for e in lines if e["kind"] == "operator" and "budget" in e["reason"]]
    assert op["details"]["source"] == "operator" and op["details"]["accepted"]


def test_the_emergency_stop_gives_0_V(live, page):
    page.click("#b-estop")
    page.wait_for_function(
        "() => window.__console.status && window.__console.status.estop === true", timeout=30_000
    )
    reply = page.evaluate("() => window.__console.lastReply")
    t_stop = reply["body"]["t"]
    page.wait_for_function(f"() => window.__console.status.t > {t_stop + 1.0}", timeout=30_000)
    cols, rows = _samples(live, page)
    i_t, i_vp, i_vy = cols.index("t"), cols.index("v_pitch"), cols.index("v_yaw")
    after = [(r[i_vp], r[i_vy]) for r in rows if r[i_t] > t_stop + 1e-9]
    assert len(after) > 50 and all(v == (0.0, 0.0) for v in after)
    assert "EMERGENCY STOP" in page.inner_text("#ctrl")
