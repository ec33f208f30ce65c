"""install_signal_close: finish a bag properly on SIGINT/SIGTERM."""
from __future__ import annotations

import os
import signal
from collections.abc import Callable, Iterable
from typing import Any

from .writer import BagWriter


def install_signal_close(writer: BagWriter,
                         signals: Iterable[int] = (signal.SIGINT, signal.SIGTERM)) -> Callable[[], None]:
    """On each of ``signals``: close ``writer`` (summary + footer), then act as before the install
    (SIGINT -> KeyboardInterrupt, SIGTERM -> default termination). If the signal lands while the
    writer is mid-write, the close runs right after that write completes. Main thread only.

    Returns a function that restores the previous handlers.
    """
    sigs = list(signals)
    previous: dict[int, Any] = {s: signal.getsignal(s) for s in sigs}

    def restore() -> None:
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)

    def handler(signum: int, frame: Any) -> None:
        def finish() -> None:
            writer.close()
            prev = previous.get(signum)
            restore()
            if callable(prev):
                prev(signum, frame)
            elif prev == signal.SIG_DFL or prev is None:
                os.kill(os.getpid(), signum)

        lock_owned = getattr(writer._lock, "_is_owned", lambda: False)()
        if writer._busy or lock_owned:
            writer._deferred = finish
        else:
            finish()

    for s in sigs:
        signal.signal(s, handler)
    return restore
