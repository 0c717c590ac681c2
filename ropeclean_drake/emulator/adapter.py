"""A CAN adapter with several transmit mailboxes, for the emulated bench's master side."""

from __future__ import annotations

import threading


class MailboxAdapter:
    """A CAN adapter with several transmit mailboxes: frames queued within ``hold`` s of each
    other go out together by priority (lowest identifier first), as arbitration orders them when
    the bus was busy at queueing time; a SYNC (0x080) queued after RPDOs overtakes them."""

    def __init__(self, send, hold: float = 0.0005):
        self._send, self.hold = send, hold
        self._queue, self._lock, self._timer = [], threading.Lock(), None

    def __call__(self, msg, timeout=None):
        with self._lock:
            self._queue.append(msg)
            if self._timer is None:
                self._timer = threading.Timer(self.hold, self._flush)
                self._timer.daemon = True
                self._timer.start()

    def _flush(self):
        with self._lock:
            queue, self._queue, self._timer = self._queue, [], None
        for msg in sorted(queue, key=lambda m: m.arbitration_id):
            self._send(msg)
