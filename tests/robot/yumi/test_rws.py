"""The RWS client against the fake controller on loopback: one Digest handshake, cookies, retries, typed faults."""

import asyncio

import pytest

from server.robot.faults import CommunicationTimeout, ControllerError
from server.robot.loopback import serve
from server.robot.yumi.fake_rws import SESSION_COOKIE, FakeRwsController
from server.robot.yumi.literals import JointTarget
from server.robot.yumi.rws import RwsAuthError, RwsClient, RwsConfig, RwsError


@pytest.fixture
async def fake():
    controller = FakeRwsController()
    async with serve(controller.app) as url:
        controller.url = url
        yield controller


def _client(fake, **kw) -> RwsClient:
    return RwsClient(RwsConfig(base_url=fake.url, retry_backoff_s=0.001, **kw))


async def test_many_calls_cost_one_digest_handshake_and_close_logs_out(fake):
    async with _client(fake) as rws:
        assert await rws.ctrlstate() == "motoron"
        assert await rws.opmode() == "AUTO"
        assert (await rws.system())["rwversion"].startswith("6.")
        assert await rws.execution() == "running"
        assert rws.cookies.get(SESSION_COOKIE)
        assert "ABBCX" in rws.cookies
    assert fake.challenges == 1
    assert fake.logouts == 1


async def test_expired_session_reauthenticates_by_itself(fake):
    async with _client(fake) as rws:
        await rws.ctrlstate()
        fake.expire_sessions()
        assert await rws.opmode() == "AUTO"
    assert fake.challenges == 2


async def test_wrong_password_is_an_auth_error(fake):
    async with RwsClient(RwsConfig(base_url=fake.url, password="nope")) as rws:
        with pytest.raises(RwsAuthError, match="HTTP 401"):
            await rws.ctrlstate()


async def test_503_is_retried_for_reads_only(fake):
    async with _client(fake) as rws:
        await rws.ctrlstate()
        fake.fail_with_503(2)
        assert await rws.ctrlstate() == "motoron"  # third attempt
        fake.fail_with_503(1)
        with pytest.raises(RwsError, match="HTTP 503"):
            await rws.stop_rapid()
    assert fake.state.execution == "running"  # the refused write did not act, and was not re-sent


async def test_a_slow_controller_is_a_communication_timeout(fake):
    async with _client(fake, timeout_s=0.2, get_attempts=1) as rws:
        await rws.ctrlstate()
        fake.delay_s = 1.0
        with pytest.raises(CommunicationTimeout, match=r"no answer within 0\.2 s"):
            await rws.opmode()
        fake.delay_s = 0.0


async def test_rapid_data_modules_and_files(fake):
    module = b"MODULE SGTM_Server\n  PERS num cmd_seq := 0;\n  PERS num ack_seq := 0;\nENDMODULE\n"
    async with _client(fake) as rws:
        await rws.stop_rapid()
        await rws.upload("$HOME/sgtm_server.mod", module)
        assert await rws.download("$HOME/sgtm_server.mod") == module
        async with rws.mastership():
            assert fake.state.master is not None
            await rws.load_module("T_ROB_L", "$HOME/sgtm_server.mod")
        assert fake.state.master is None
        assert await rws.read_symbol("T_ROB_L", "SGTM_Server", "cmd_seq") == "0"
        await rws.write_symbol("T_ROB_L", "SGTM_Server", "cmd_seq", "7")
        assert await rws.read_symbol("T_ROB_L", "SGTM_Server", "cmd_seq") == "7"
        sent = [r for r in fake.requests if r.method == "POST" and r.path.endswith("/cmd_seq")]
        assert sent[-1].form == {"value": "7"} and sent[-1].query["action"] == "set"
        with pytest.raises(RwsError, match="no symbol"):
            await rws.read_symbol("T_ROB_L", "SGTM_Server", "missing")


async def test_mastership_is_released_when_the_block_fails_and_refused_when_held(fake):
    async with _client(fake) as rws:
        with pytest.raises(ZeroDivisionError):
            async with rws.mastership():
                raise ZeroDivisionError
        assert fake.state.master is None
        fake.hold_mastership_elsewhere()
        with pytest.raises(RwsError, match="held by another client"):
            async with rws.mastership():
                pytest.fail("mastership was granted while another client held it")


async def test_joint_targets_and_the_event_log(fake):
    fake.state.joints["ROB_L"] = JointTarget((1.0, 2.0, 3.0, 4.0, 5.0, 6.0), (7.0,) + (9e9,) * 5)
    fake.add_elog(10010, "Motors OFF state", msgtype=1)
    seq = fake.add_elog(50204, "Motion supervision", desc="ROB_L")
    async with _client(fake) as rws:
        jt = await rws.jointtarget("ROB_L")
        assert jt.rax_deg == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0) and jt.eax_deg[0] == 7.0
        log = await rws.elog()
        assert [m.code for m in log] == [10010, 50204]
        assert [m.code for m in await rws.elog(since_seq=seq - 1)] == [50204]
        with pytest.raises(ControllerError):
            await rws.jointtarget("ROB_X")


async def test_motors_cannot_be_switched_on_in_emergency_stop(fake):
    fake.emergency_stop()
    async with _client(fake) as rws:
        assert await rws.ctrlstate() == "emergencystop"
        with pytest.raises(RwsError, match="HTTP 403"):
            await rws.post("/rw/panel/ctrlstate", "setctrlstate", {"ctrl-state": "motoron"})
        with pytest.raises(RwsError, match="cannot start RAPID"):
            await rws.start_rapid()


async def test_concurrent_writes_are_serialised(fake):
    fake.state.symbols[("T_ROB_L", "M", "x")] = "0"
    async with _client(fake) as rws:
        await asyncio.gather(*(rws.write_symbol("T_ROB_L", "M", "x", str(i)) for i in range(10)))
    writes = [r.form["value"] for r in fake.requests if r.path.endswith("/M/x")]
    assert writes == [str(i) for i in range(10)]


async def test_subscriptions_push_changes_with_the_session_cookies_until_the_socket_drops(fake):
    fake.state.symbols[("T_ROB_L", "M", "ack_seq")] = "0"
    async with _client(fake) as rws:
        sub = await rws.subscribe(["/rw/rapid/symbol/data/RAPID/T_ROB_L/M/ack_seq;value"], priority=2)
        await rws.write_symbol("T_ROB_L", "M", "ack_seq", "3")
        event = await asyncio.wait_for(sub.__anext__(), 2.0)
        assert event.resource.endswith("/ack_seq;value") and event.values["value"] == "3"
        form = next(r.form for r in fake.requests if r.path == "/subscription")
        assert form["1-p"] == "2"
        await fake.drop_websockets()
        with pytest.raises(StopAsyncIteration):
            await asyncio.wait_for(sub.__anext__(), 2.0)
        await sub.close()
    assert fake.challenges == 1  # the socket rode on the session's cookies
