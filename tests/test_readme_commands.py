"""The README's commands exist as written: every `biped` and `biped-ros` line of its code
blocks parses with the programs' own parsers (a documented flag or subcommand that no longer
exists fails here), and the ones that take a few seconds run and succeed."""
from __future__ import annotations

import re
import shlex
import subprocess

import pytest

from conftest import ROOT

PROGRAMS = ("biped", "biped-ros")
# Documented commands that finish within a few seconds and need no running system.
QUICK = (("biped", "gait", "list"), ("biped", "gait", "check"), ("biped", "gains"),
         ("biped", "simulate"))


def readme_blocks() -> list[str]:
    text = (ROOT / "README.md").read_text()
    return re.findall(r"^```[a-z]*\n(.*?)^```", text, flags=re.S | re.M)


def readme_commands() -> list[list[str]]:
    """Each command line of the README's code blocks, as argv: comments dropped, optional
    ``[...]`` parts kept, the first of ``a|b`` alternatives, ``<placeholders>`` filled."""
    out = []
    for block in readme_blocks():
        for line in block.splitlines():
            line = line.split(" # ")[0].split("  #")[0].strip()
            for part in line.split("; "):
                words = shlex.split(part) if part else []
                if not words or words[0] not in PROGRAMS or "|" in words:
                    continue
                argv = []
                for w in words:
                    w = w.strip("[]")
                    if re.fullmatch(r"[\w-]+(\|[\w-]+)+", w):
                        w = w.split("|")[0]
                    argv.append(re.sub(r"<[^>]+>", "x", w))
                out.append(argv)
    return out


def parser(program: str):
    if program == "biped":
        from biped_core.cli import build_parser
    else:
        from biped_bringup.tools.cli import build_parser
    return build_parser()


def test_the_readme_documents_both_programs():
    seen = {argv[0] for argv in readme_commands()}
    assert seen == set(PROGRAMS) and len(readme_commands()) >= 25


@pytest.mark.parametrize("argv", readme_commands(), ids=lambda a: " ".join(a)[:60])
def test_every_documented_command_parses(argv):
    try:
        parser(argv[0]).parse_args(argv[1:])
    except SystemExit as exc:
        pytest.fail(f"{' '.join(argv)}: refused by its parser (status {exc.code})")


QUICK_LINES = [a for a in readme_commands() if any(tuple(a[:len(q)]) == q for q in QUICK)]


@pytest.mark.parametrize("argv", QUICK_LINES, ids=lambda a: " ".join(a))
def test_the_quick_documented_commands_run(argv):
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip()


def shown_outputs() -> list[tuple[list[str], list[str]]]:
    """The blocks that show a quick command and what it prints: (its argv, the printed lines
    the block gives; ``...`` stands for lines left out)."""
    out = []
    for block in readme_blocks():
        first, *rest = block.splitlines() or [""]
        shown = [line for line in rest if line.strip() and line.strip() != "..."
                 and not line.startswith(PROGRAMS)]
        argv = shlex.split(first) if first.startswith(PROGRAMS) else []
        if shown and any(tuple(argv[:len(q)]) == q for q in QUICK):
            out.append((argv, shown))
    return out


def test_the_readme_has_shown_outputs():
    assert shown_outputs()


@pytest.mark.parametrize("argv, shown", shown_outputs(), ids=lambda a: " ".join(a)[:60])
def test_the_output_the_readme_shows_is_what_the_command_prints(argv, shown):
    """A README example that shows a command's output (the physical-validity verdict of a
    K1 walk) shows what the command prints now, line for line (it once showed an older
    wording of the verdict line)."""
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=120, cwd=ROOT)
    printed = proc.stdout.splitlines()
    for line in shown:
        assert line in printed, (line, proc.stdout[-1500:])
