"""The ``plow-slip`` command line run in the test's own process, its output captured."""
import contextlib
import io

from plow_slip_ros.cli.main import main


def cli(*argv: str) -> tuple[int, str, str]:
    """``plow-slip ARGV`` in this process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(argv))
    return rc, out.getvalue(), err.getvalue()
