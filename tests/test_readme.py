"""The README's set-up commands are the ones CI runs, and every documented command exists."""

import re
from pathlib import Path

from mocapwhip.cli import SUBCOMMANDS, build_parser

REPO = Path(__file__).resolve().parents[1]


def _bash_blocks(text: str) -> list[str]:
    return [b.strip() for b in re.findall(r"```bash\n(.*?)```", text, flags=re.S)]


def test_ci_runs_the_readme_test_command_verbatim():
    blocks = _bash_blocks((REPO / "README.md").read_text())
    test_cmd = next(b for b in blocks if "pytest" in b)
    ci = (REPO / ".ci" / "run").read_text()
    assert test_cmd in ci.splitlines(), "README test command and .ci/run have drifted apart"
    assert "set -euo pipefail" in ci  # a pytest exit 5 (no tests collected) fails the run


def test_readme_main_job_runs_analyze_on_the_bundled_session():
    blocks = _bash_blocks((REPO / "README.md").read_text())
    main_cmd = next(b for b in blocks if "analyze" in b)
    assert main_cmd.endswith("mocapwhip analyze --out results")


def test_every_documented_subcommand_is_registered():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) == set(SUBCOMMANDS)
    readme = (REPO / "README.md").read_text()
    for name in SUBCOMMANDS:
        assert f"`mocapwhip {name}" in readme, f"README does not document `mocapwhip {name}`"
