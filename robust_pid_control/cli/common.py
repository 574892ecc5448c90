"""What every command-line entry point shares: one readable error line, never a traceback."""

import sys

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class CliError(Exception):
    """A user-facing failure: the message is printed as one line and the command exits non-zero."""

    def __init__(self, message, status=EXIT_USAGE):
        super().__init__(message)
        self.status = status


def summary_line(docstring):
    """The first line of a module docstring as plain text for ``--help`` (reST ``code`` marks dropped)."""
    return docstring.split("\n", 1)[0].replace("``", "")


def require_plotting(alternative):
    """Fail fast, before any work starts, when figures are asked for but matplotlib (an optional
    dependency of the figures only) cannot be imported: one line naming the package and
    ``alternative`` (how to run without figures)."""
    try:
        import matplotlib.backends.backend_agg  # noqa: F401  (what Figure.savefig renders PNGs with)

        import robust_pid_control.analysis.figures  # noqa: F401
    except ImportError as error:
        raise CliError(f"figures need the Python package matplotlib, which cannot be imported ({error}); "
                       f"install it (pip install matplotlib) or {alternative}") from None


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
