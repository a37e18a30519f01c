"""The manual and the docs say what the code does: the README's command table matches the
CLI, its results are generated from benchmarks/results/, and every doc the code cites is in
the repository."""

import argparse
import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _subparsers() -> dict:
    from mjx_compose.app.cli import build_parser

    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _command_table() -> list[str]:
    readme = (ROOT / "README.md").read_text()
    table = readme.split("## Commands", 1)[1].split("\n## ", 1)[0]
    return [line for line in table.splitlines() if line.startswith("| `mjx-compose ")]


def test_the_readme_command_table_names_every_command_and_only_real_flags():
    commands = _subparsers()
    rows = _command_table()
    named = {row.split("`mjx-compose ")[1].split()[0].rstrip("`") for row in rows}
    assert named == set(commands)
    for row in rows:
        command = row.split("`mjx-compose ")[1].split()[0].rstrip("`")
        flags = {f for action in commands[command]._actions for f in action.option_strings}
        for flag in re.findall(r"(?<![\w-])--[a-z][a-z-]*", row):
            assert flag in flags, f"README: `{command} {flag}` is not an option"


def test_the_results_in_the_readme_and_docs_are_generated_from_the_benchmarks():
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "report.py"), "--check"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr


def test_every_doc_the_code_cites_is_in_the_repository():
    cited = set()
    for folder in ("mjx_compose", "controllers", "learning", "viz", "benchmarks", "tools",
                   "models", "tests"):
        for path in (ROOT / folder).rglob("*"):
            if path.suffix in (".py", ".xml"):
                cited |= set(re.findall(r"docs/[\w-]+\.md", path.read_text()))
    assert cited, "the code cites no docs at all"
    for doc in cited | {"docs/design.md", "docs/paper.md", "docs/results.md", "docs/tuning.md"}:
        assert (ROOT / doc).is_file(), doc
    for path in (ROOT / "mjx_compose").rglob("*.py"):
        assert not re.search(r"\b(DESIGN|PAPER)\.md", path.read_text()), path
