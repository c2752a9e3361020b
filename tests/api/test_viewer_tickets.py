"""Viewer tickets: good for one credential, one trial and a limited time, and not forgeable."""

from server.api.viewer_tickets import ViewerTickets


def test_a_ticket_is_bound_to_its_trial_and_expires() -> None:
    t = ViewerTickets(ttl_s=60, key=b"k" * 32)
    ticket = t.issue("s", 3, 7, now=1000.0)
    ok = t.check(ticket, 7, now=1030.0)
    assert ok is not None and (ok.kind, ok.credential_id, ok.trial_id) == ("s", 3, 7)
    assert t.check(ticket, 8, now=1030.0) is None
    assert t.check(ticket, 7, now=1061.0) is None


def test_tampered_foreign_or_junk_tickets_are_refused() -> None:
    t = ViewerTickets(key=b"k" * 32)
    ticket = t.issue("t", 3, 7)
    cred, trial, exp, mac = ticket.split(".")
    assert t.check(f"s3.{trial}.{exp}.{mac}", 7) is None  # a session instead of the token
    assert t.check(f"t1.{trial}.{exp}.{mac}", 7) is None  # another token
    assert t.check(f"{cred}.{trial}.{int(exp) + 9999}.{mac}", 7) is None  # a longer life
    assert ViewerTickets(key=b"x" * 32).check(ticket, 7) is None  # another service's key
    for junk in (
        None,
        "",
        "a.b.c.d",
        "s1.2.3",
        "x" * 500,
        f"{cred}.{trial}.{exp}.{mac[:-1]}\u00e9",
        f"{cred}.{trial}.{exp}.{mac}\n",
        "s1.7.99999999999.\u00e9\u00e9\u00e9",
    ):
        assert t.check(junk, 7) is None
