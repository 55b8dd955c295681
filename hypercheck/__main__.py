import os
import signal


def _exit_at_once(signum, frame):  # noqa: ARG001
    # Ctrl-C while the interpreter loads the package: end quietly (cli.run installs its own, the same).
    os.write(2, b"hypercheck: interrupted\n")
    os._exit(128 + signum)


signal.signal(signal.SIGINT, _exit_at_once)

from .cli.commands import run  # noqa: E402 - after the handler, which must come first

run()
