"""The test harness's warm ``spacecosim`` (tests/warm_cli.py): its server outlives the thread that started it."""

from __future__ import annotations

import os
import threading
import time

import warm_cli
from helpers import REPO_ROOT


def test_a_server_started_from_a_thread_that_ends_serves_the_next_call():
    """Linux sends a child's parent-death signal (PR_SET_PDEATHSIG, which the server asks for) when the *thread*
    that started the child ends: a first ``run_cli`` from a test's pool thread killed the server once that
    thread ended, and a later command read "connection reset". The server is started from a thread that lives
    as long as the process, so the next call is served by the same, living server."""
    cli = warm_cli.WarmCli()
    answers = []
    try:
        first = threading.Thread(target=lambda: answers.append(
            cli.run(["--help"], timeout_s=120, cwd=REPO_ROOT, env=dict(os.environ))))
        first.start()
        first.join()
        server = cli._server
        time.sleep(1.0)  # a parent-death signal sent when that thread ended has been delivered by now
        answers.append(cli.run(["--help"], timeout_s=120, cwd=REPO_ROOT, env=dict(os.environ)))
        assert [a.returncode for a in answers] == [0, 0]
        assert cli._server is server and server.poll() is None  # the same server, alive
    finally:
        cli.close()


def test_warm_python_code_runs_as_in_a_fresh_interpreter(tmp_path):
    """``run_python(code, warm=True)`` gives what ``python -c code`` gives: its output, exit status, traceback,
    working directory, environment, ``sys.argv`` and ``sys.path[0]`` (the independent reference: the same code
    in a fresh interpreter)."""
    from helpers import run_python

    codes = ["import os, sys; print(sys.argv, repr(sys.path[0]), os.getcwd(), os.environ['PROBE'])",
             "import sys; print('out'); print('err', file=sys.stderr); sys.exit(3)",
             "raise SystemExit('a message')",
             "1 / 0"]
    for code in codes:
        warm, fresh = (run_python(code, cwd=tmp_path, env={"PROBE": "x"}, warm=w) for w in (True, False))
        assert warm.args[1] == "-c" and warm.args != fresh.args  # forked from the server, not a fresh process
        assert (warm.returncode, warm.stdout) == (fresh.returncode, fresh.stdout), code
        assert warm.stderr.splitlines()[-1:] == fresh.stderr.splitlines()[-1:], code
