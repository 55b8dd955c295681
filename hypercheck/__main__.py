import os
import signal


def _exit_at_once(signum, frame):  # noqa: ARG001
    # Ctrl-C while the interpreter loads the package: end quietly (cli.run installs its own, the same).
    os.write(2, b"hypercheck: interrupted\n")
    os._exit(128 + signum)


# Only when run (`python -m hypercheck`): a worker process started by spawn imports this module
# as __mp_main__, and must not start a second command.
if __name__ == "__main__":
    signal.signal(signal.SIGINT, _exit_at_once)

    from .cli.commands import run  # after the handler, which must come first

    run()
