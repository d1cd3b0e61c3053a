"""Where the repository is: the folder that holds ``orchestrator/``, ``fmus/`` and ``scenarios/`` (a module of
its own so that the commands name shipped files without importing the build machinery)."""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
