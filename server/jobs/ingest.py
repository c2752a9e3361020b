"""Commit a running trial's events as they arrive: event rows, frame rows for captures, live progress, and at
the end the result with the simulator's automatic failure modes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.ext.asyncio import async_sessionmaker

from server.db.models import EventRecord, FailureRecord, FailureSource, FrameRecord, Trial
from server.jobs.bus import EventBus


def attempt_dir(trials_dir: Path, trial_id: int, attempt: int) -> Path:
    return trials_dir / str(trial_id) / f"attempt-{attempt}"


class TrialIngest:
    """Writes one attempt of one trial. Every event is its own short transaction: a crash loses nothing that
    was sent before it."""

    def __init__(self, sm: async_sessionmaker, bus: EventBus, data_dir: Path, trial_id: int, attempt: int) -> None:
        self.sm, self.bus, self.data_dir = sm, bus, data_dir
        self.trial_id, self.attempt = trial_id, attempt
        self.dir = attempt_dir(data_dir / "trials", trial_id, attempt)
        self._next_frame: int | None = None
        self._next_seq = 0
        self._last_t = 0.0
        self.finished: dict[str, Any] | None = None

    def _rel(self, p: Path) -> str:
        return str(p.relative_to(self.data_dir))

    async def event(self, payload: dict[str, Any]) -> None:
        kind = str(payload.get("type", "unknown"))
        seq = int(payload.get("seq", self._next_seq))
        self._next_seq = seq + 1
        t = float(payload.get("t", self._last_t))
        self._last_t = t
        async with self.sm() as s, s.begin():
            s.add(EventRecord(trial_id=self.trial_id, attempt=self.attempt, seq=seq, type=kind, t=t, payload=payload))
            progress: dict[str, Any] = {"clock_s": t}
            if kind == "action_started":
                progress.update(current_primitive=payload.get("primitive"), actions=int(payload["index"]) + 1)
            elif kind in ("action_finished", "trial_finished"):
                progress["current_primitive"] = None
            if kind == "trial_finished":
                self.finished = payload
                result = payload.get("result") or {}
                progress["result"] = result
                for mode in result.get("failure_modes", []):
                    s.add(
                        FailureRecord(
                            trial_id=self.trial_id,
                            mode=mode,
                            source=FailureSource.AUTO,
                            note=f"simulator rule ({result.get('reason', '')})",
                        )
                    )
            if kind == "captured":
                if self._next_frame is None:
                    n = await s.scalar(select(func.max(FrameRecord.n)).where(FrameRecord.trial_id == self.trial_id))
                    self._next_frame = 0 if n is None else n + 1
                stem = self.dir / "frames" / f"{int(payload['frame_id']):05d}"
                s.add(
                    FrameRecord(
                        trial_id=self.trial_id,
                        n=self._next_frame,
                        attempt=self.attempt,
                        frame_id=int(payload["frame_id"]),
                        purpose=str(payload.get("purpose", "")),
                        gray_path=self._rel(Path(f"{stem}_gray.png")),
                        depth_path=self._rel(Path(f"{stem}_depth.png")),
                        t=t,
                    )
                )
                self._next_frame += 1
            await s.execute(
                update(Trial)
                .where(Trial.id == self.trial_id)
                .values(**progress)
                .execution_options(synchronize_session=False)
            )
        self.bus.publish(self.trial_id)

    async def note(self, message: str, **extra: Any) -> None:
        """A service event (requeue, interruption, worker error) in the trial's log."""
        async with self.sm() as s:
            top = await s.scalar(
                select(func.max(EventRecord.seq)).where(
                    EventRecord.trial_id == self.trial_id, EventRecord.attempt == self.attempt
                )
            )
        self._next_seq = max(self._next_seq, (top + 1) if top is not None else 0)
        await self.event({"type": "service", "seq": self._next_seq, "t": self._last_t, "message": message, **extra})
