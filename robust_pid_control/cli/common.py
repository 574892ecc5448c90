"""What every command-line entry point shares: one readable error line, never a traceback."""

import sys

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class CliError(Exception):
    """A user-facing failure: the message is printed as one line and the command exits non-zero."""

    def __init__(self, message, status=EXIT_USAGE):
        super().__init__(message)
        self.status = status


def run_cli(name, body, argv=None):
    """Run ``body(argv)`` and turn expected failures into ``name: error: ...`` and an exit status."""
    try:
        return body(sys.argv[1:] if argv is None else argv) or 0
    except CliError as error:
        print(f"{name}: error: {error}", file=sys.stderr)
        return error.status
    except (ValueError, OSError) as error:
        print(f"{name}: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
