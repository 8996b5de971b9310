"""The disable at a stop, retried until every motor confirms it, and the report of what it got.

A Damiao motor confirms with a reply whose status nibble is "disabled" (or a fault status: a
faulted motor applies no torque); a Katz/AK reply carries no status, so a reply to the disable
frame is the best evidence it has (``answered``). Disable frames go out in rounds to the motors
not yet confirmed, each round waits ``round_s`` for replies, until all are confirmed or
``deadline_s`` has passed (a refusing bus counts against the same deadline). A motor left
unconfirmed is reported with what should stop it: its watchdog (the TIMEOUT read back at
configure) or nothing (no watchdog armed: it may still hold its last torque).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from ama_pin.hardware import mit_codec as mc

__all__ = ["DisableReport", "disable_until_confirmed", "DISABLE_DEADLINE_S", "DISABLE_ROUND_S"]

DISABLE_DEADLINE_S = 0.25
"""How long a stop keeps sending disable frames to a motor that has not confirmed [s]."""
DISABLE_ROUND_S = 0.005
"""How long each round of disable frames waits for the replies [s]."""

_NO_TORQUE = {int(s) for s in mc.DamiaoStatus} - {int(mc.DamiaoStatus.ENABLED)}


@dataclass
class DisableReport:
    """Per joint (1-based): ``confirmed`` (a reply said disabled), ``answered`` (a Katz reply to
    the disable, no status to read), or why it is unconfirmed; ``rounds`` of frames sent."""

    confirmed: list = field(default_factory=list)
    answered: list = field(default_factory=list)
    unconfirmed: dict = field(default_factory=dict)
    rounds: int = 0
    elapsed_s: float = 0.0

    @property
    def all_confirmed(self) -> bool:
        return not self.unconfirmed

    def as_dict(self) -> dict:
        return {"confirmed_disabled": self.confirmed, "answered_disable": self.answered,
                "unconfirmed": {str(j): why for j, why in self.unconfirmed.items()},
                "disable_rounds": self.rounds, "disable_s": round(self.elapsed_s, 4)}

    def text(self) -> str:
        """One line for the log and the stop reason."""
        parts = []
        if self.confirmed:
            parts.append(f"joint(s) {', '.join(map(str, self.confirmed))} confirmed disabled")
        if self.answered:
            parts.append(f"joint(s) {', '.join(map(str, self.answered))} answered the disable "
                         "(no status in their replies)")
        for j, why in self.unconfirmed.items():
            parts.append(f"joint {j} NOT confirmed: {why}")
        return "; ".join(parts)


def disable_until_confirmed(transport, routers, config, watchdog_s: dict,
                            deadline_s: float = DISABLE_DEADLINE_S,
                            round_s: float = DISABLE_ROUND_S) -> DisableReport:
    """Send disable frames until every motor of ``config`` confirms, or ``deadline_s``.

    Args:
        transport: the open :class:`~ama_pin.hardware.transport.CanBuses`.
        routers: channel → :class:`~ama_pin.hardware.routing.ReplyRouter`.
        config: the motors file.
        watchdog_s: joint → the watchdog armed on that motor [s] (absent: none armed).
        deadline_s: give up after this long [s] (monotonic clock).
        round_s: each round's wait for replies [s].
    """
    start = time.monotonic()
    report = DisableReport()
    pending = {i for i in range(len(config.motors))}
    last_error: dict[int, str] = {}
    while pending and time.monotonic() - start < deadline_s:
        report.rounds += 1
        for i in sorted(pending):
            m = config.motors[i]
            try:
                transport.send(config.channel_of(m), m.can_id, mc.EXIT_MOTOR_MODE)
            except transport.errors as exc:
                last_error[i] = f"disable frame refused by the bus ({exc})"
        end = time.monotonic() + round_s
        while pending and (remaining := end - time.monotonic()) > 0:
            got = transport.recv(remaining)
            if got is None:
                break
            channel, msg = got
            routed = routers[channel].route(msg) if channel in routers else None
            if routed is None or routed.kind != "reply" or routed.index not in pending:
                continue
            status = routed.reply.status
            joint = config.motors[routed.index].joint
            if status is None:
                report.answered.append(joint)
            elif int(status) in _NO_TORQUE:
                report.confirmed.append(joint)
            else:
                continue  # still enabled: the next round asks again
            pending.discard(routed.index)
    for i in sorted(pending):
        m = config.motors[i]
        why = last_error.get(i, "no reply saying disabled")
        wd = watchdog_s.get(m.joint)
        report.unconfirmed[m.joint] = (
            f"{why} within {deadline_s * 1e3:.0f} ms; expected to stop on its own watchdog "
            f"within {wd * 1e3:g} ms of the last frame" if wd else
            f"{why} within {deadline_s * 1e3:.0f} ms and NO motor watchdog armed: it may still "
            "hold its last torque — cut the motor power")
    report.confirmed.sort()
    report.answered.sort()
    report.elapsed_s = time.monotonic() - start
    return report
