"""The README as a user meets it: its two commands are what CI runs, and every file path, CLI
command and flag it names exists (parsed with the real ``xv15`` parser)."""

from __future__ import annotations

import re
import shlex
import tomllib
from pathlib import Path

import pytest

from xv15gym.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
CI_RUN = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
VENV = ("python3 -m venv .venv", ". .venv/bin/activate")
# What the README names that a command writes, not the repository holds.
GENERATED = ("out/", "~/")


def _two_commands() -> list[str]:
    block = re.search(r"```bash\n(.*?)```", README, re.S)
    assert block and README.index(block.group(0)) < README.index("\n## "), "commands first"
    lines = [ln for ln in block.group(1).splitlines() if ln.strip()]
    assert len(lines) == 2, lines
    return lines


def _steps(command: str) -> list[str]:
    steps = [s.strip() for s in command.split("&&")]
    assert tuple(steps[:2]) == VENV, "each command starts in a fresh venv"
    return steps[2:]


def _ci_lines() -> list[str]:
    return [ln.strip() for ln in CI_RUN.splitlines() if ln.strip() and not ln.startswith("#")]


def test_the_second_command_is_what_ci_runs():
    """.ci/run runs each step of the README's second command, in order, as written."""
    steps = _steps(_two_commands()[1])
    ci = _ci_lines()
    at = [ci.index(s) if s in ci else -1 for s in steps]
    assert -1 not in at, f"steps of the README's test command missing from .ci/run: {steps}"
    assert at == sorted(at)
    assert steps[-1].startswith("python -m pytest")


def test_the_first_command_installs_extras_that_exist_and_runs_the_demo():
    install, run = _steps(_two_commands()[0])
    extras = set(re.search(r'"\.\[([a-z,]+)\]"', install).group(1).split(","))
    with (ROOT / "pyproject.toml").open("rb") as fh:
        declared = set(tomllib.load(fh)["project"]["optional-dependencies"])
    assert extras <= declared
    assert "casadi" not in install and "torch" not in install  # the main job needs no solver
    argv = shlex.split(run)
    assert argv[:2] == ["xv15", "demo"]
    build_parser().parse_args(argv[1:])


def _subcommands() -> dict[str, set[str]]:
    parser = build_parser()
    (sub,) = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
    return {
        name: {opt for a in p._actions for opt in a.option_strings}
        for name, p in sub.choices.items()
    }


def _code_lines() -> list[str]:
    blocks = re.findall(r"```bash\n(.*?)```", README, re.S)
    return [ln for b in blocks for ln in b.splitlines() if ln.startswith("xv15 ")]


def test_every_command_line_in_the_readme_parses():
    """Each ``xv15 ...`` line of the README's shell blocks is accepted by the parser as
    written (comments dropped), so no flag, choice or number in them is stale."""
    lines = _code_lines()
    assert len(lines) >= 15
    parser, subs = build_parser(), _subcommands()
    for line in lines:
        argv = shlex.split(line, comments=True)
        # Spelled out in full (argparse would accept an abbreviation).
        for f in (a.split("=")[0] for a in argv if a.startswith("--")):
            assert f in subs[argv[1]], f"README: `{line}`: {f} is not an option of {argv[1]}"
        try:
            parser.parse_args(argv[1:])
        except SystemExit:  # pragma: no cover - the failure path
            pytest.fail(f"README: `{line}` is not a valid xv15 command line")


def test_every_flag_the_readme_names_belongs_to_its_command():
    """Inline `xv15 <command>` and `--flag` mentions: the command exists, and each flag is one
    of the command named on the same line (or, on a line naming none, of some command)."""
    subs = _subcommands()
    every_flag = set().union(*subs.values())
    seen = 0
    for line in README.splitlines():
        spans = re.findall(r"`([^`]+)`", line)
        cmds = [m.group(1) for s in spans if (m := re.match(r"xv15 ([a-z]+)", s))]
        for c in cmds:
            assert c in subs, f"README names `xv15 {c}`, which does not exist"
        flags = {f for s in spans for f in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", s)}
        flags -= {"--help"}
        allowed = set().union(*(subs[c] for c in cmds)) if cmds else every_flag
        for f in flags:
            assert f in allowed, f"README line names {f} for {cmds or 'xv15'}: {line.strip()}"
            seen += 1
    assert seen >= 5


def _named_paths() -> set[str]:
    spans = re.findall(r"`([^`\n]+)`", README) + re.findall(r"\]\(([^)]+)\)", README)
    out = set()
    for s in spans:
        for tok in s.split():
            tok = tok.strip("\"'(),")
            if tok.startswith(GENERATED) or "<" in tok or "://" in tok or tok.startswith("-"):
                continue
            if "/" in tok or re.fullmatch(r"[A-Z]+\.md", tok):
                out.add(tok.split("::")[0].rstrip("/"))
    return out


def test_every_path_the_readme_names_exists():
    paths = _named_paths()
    assert {"docs/validation.md", "scripts/install-dev.sh", ".ci/run"} <= paths
    missing = [p for p in sorted(paths) if not (ROOT / p).exists() and not list(ROOT.glob(p + "*"))]
    assert not missing, f"README names paths that do not exist: {missing}"
