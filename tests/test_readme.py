"""The README's two fresh-machine commands are the ones CI runs, word for word."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def readme_commands() -> list[str]:
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    start = lines.index("```bash")
    return lines[start + 1 : start + 3]


def test_ci_runs_the_readmes_main_job_and_its_test_command():
    main_job, tests = readme_commands()
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert main_job in ci and "stapp " in main_job
    assert tests in ci and ci.index(tests) > ci.index(main_job) and "pytest" in tests
    # and the slow tests the default command deselects, as the README says
    slow = '.venv/bin/python -m pytest -m "slow and not expensive"'
    assert slow in ci and f"`{slow}` (CI does)" in (ROOT / "README.md").read_text(encoding="utf-8").replace("\n", " ")
