"""The first lines of trackbound_plot.py and trackbound_report.py when run as scripts.

Kept apart from both so that each can take SIGINT and SIGTERM over before its imports of
matplotlib and numpy, which take about a second: this module imports only the standard library.
"""

import os
import signal


def end_at_once_on_signals(prog):
    """Until the script's main() takes over (trackbound_plot.stop_on_signals), SIGINT and SIGTERM
    end it at once with one line: Python's own SIGINT would print a KeyboardInterrupt traceback
    from inside the imports. Nothing has been written yet."""
    def handler(signum, frame):
        name = signal.Signals(signum).name
        os.write(2, f"{prog}: interrupted ({name}) before it ended; nothing was written\n".encode())
        os._exit(128 + signum)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, handler)
    # trackbound starts the script with both blocked, so that one sent during Python's start-up
    # waits, pending, for the handler above instead of being lost: it is delivered here.
    signal.pthread_sigmask(signal.SIG_UNBLOCK, (signal.SIGINT, signal.SIGTERM))
