"""The motion process: the runner and its real-time loop in a Python process of their own.

One interpreter lets one thread run Python at a time. In the console's process the web server's
threads (50 telemetry clients, polling, the 3D view) held that lock for up to 12 ms at a stretch,
and the loop, however high its operating-system priority, waited: a missed 5 ms tick. In a process
of its own the loop shares its interpreter only with its command and sender threads, which hold
the lock for microseconds and run at real-time priority too (`HELPER_PRIORITY`), so that nothing
but the loop can take the CPU from them while they hold it. Its start-up objects are frozen for
the garbage collector, whose full collections (owned by the loop) would otherwise take 8-11 ms.

    console process                                 motion process (`python -m app.motion`)
    RemoteRunner  --control: calls and replies-->   command thread -> Runner commands
      (a FrameSource: telemetry, recorder,          RealtimeLoop thread: Runner.step every 5 ms
       safety, 3D view read it)  <--stream: frames, events, log records--  sender thread

Both connections are Unix socket pairs inherited by the child. Calls are a short whitelist
(`CALLS`); a refused command comes back as `RunRefused` with the runner's reason. The loop never
waits for the console: it appends to an outbox that a sender thread ships every
`SEND_INTERVAL_S`; if the console stops reading, frames (never events) are dropped, counted and
logged.

The motion process keeps the machine safe when the console does not: if the console's process
ends (a crash, kill -9) or stops calling for `CONSOLE_SILENCE_S` (it pings every
`PING_INTERVAL_S`), it aborts the run, and when the console is gone it exits once the arm is at
rest.
"""

from app.motion._client import MotionProcess, MotionUnavailable, RemoteRunner

__all__ = ["MotionProcess", "MotionUnavailable", "RemoteRunner"]
