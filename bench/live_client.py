"""A Foxglove client for bench/loop.py, in its own process (as the Foxglove app on a laptop would be):
subscribes to every channel of the live view at PORT and reads until killed, or with ``--stall`` stops
reading once subscribed.

    python bench/live_client.py PORT [--stall]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from foxglove_client import FoxgloveClient  # noqa: E402
from websockets.exceptions import ConnectionClosed  # noqa: E402


def main() -> None:
    port, stall = int(sys.argv[1]), "--stall" in sys.argv
    c = FoxgloveClient(port, max_queue=1 if stall else 64, receive_buffer=4096 if stall else None, timeout_s=60)
    c.pump(1.0)
    c.subscribe_all()
    if stall:
        c.pump(1.0)
        while True:
            time.sleep(1.0)
    try:
        while True:                 # read, not decoded: the decoding is Foxglove's, on its own computer
            c.ws.recv()
    except ConnectionClosed:        # the bench closed the server: done
        pass


if __name__ == "__main__":
    main()
