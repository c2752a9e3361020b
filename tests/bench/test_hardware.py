"""`sgtm bench hardware` runs the drivers over the fakes and reports a time for every command."""

from server.bench.hardware import describe, run


def test_every_command_is_timed():
    out = run(repeats=2)
    for key in ("move_ms", "sync_move_ms", "gripper_ms", "state_ms", "capture_ms"):
        assert out[key] > 0, key
    assert any("capture" in line for line in describe(out))
