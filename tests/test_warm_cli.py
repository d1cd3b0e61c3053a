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
