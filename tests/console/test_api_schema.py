"""The REST API under schemathesis: whatever the body, never a server error."""

from __future__ import annotations

import pytest

schemathesis = pytest.importorskip("schemathesis")

from hypothesis import HealthCheck, settings  # noqa: E402
from schemathesis.checks import not_a_server_error  # noqa: E402

from evoctl.console.channel import Channel  # noqa: E402
from evoctl.console.hub import Hub  # noqa: E402
from evoctl.console.server import create_app  # noqa: E402
from tests.console.conftest import FakeRun  # noqa: E402

TOKEN = "f" * 48
_channel = Channel.create()
_run = FakeRun(_channel)
_app = create_app(Hub(_channel), TOKEN, pump_interval=0.005)
schema = schemathesis.openapi.from_asgi(f"/openapi.json?token={TOKEN}", _app)


@pytest.fixture(scope="module", autouse=True)
def _running():
    _run.thread.start()
    yield
    _run.stop.set()
    _run.thread.join(5)
    _channel.close()


@schema.parametrize()
@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_server_errors(case):
    case.call_and_validate(
        headers={"Authorization": f"Bearer {TOKEN}"}, checks=[not_a_server_error]
    )
