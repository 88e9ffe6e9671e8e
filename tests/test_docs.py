"""The README is a front door whose doors open: every relative link in it and in docs/ reaches a
file (and a heading, where it names one), and every command its command map names exists."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from epds.cli import main as epds_main
from skysim.cli import main as skysim_main

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
MAINS = {"skysim": skysim_main, "epds": epds_main}


def _without_code(text: str) -> str:
    """Links are read outside code: a fenced block or an inline span may hold brackets that are
    no link (``[--seed S](...)`` never appears, but ``[...]`` options do)."""
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    return re.sub(r"`[^`\n]*`", "", text)


def _anchor(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation dropped, spaces as hyphens."""
    words = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return words.replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
    return {_anchor(line.lstrip("#")) for line in text.splitlines() if line.startswith("#")}


def _relative_links() -> list[tuple[Path, str]]:
    return [(page, target) for page in PAGES for target in LINK.findall(_without_code(page.read_text()))
            if not re.match(r"[a-z]+:", target)]


def _command_map() -> list[list[str]]:
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Command map", 1)[1].split("\n## ", 1)[0]
    return [re.match(r"\| `([^`]+)` \|", line).group(1).split()
            for line in section.splitlines() if re.match(r"\| `(make|skysim|epds) ", line)]


def _exit_status(tool: str, argv: list[str]) -> int:
    """What the command line ends with, whether its main returns the status or exits with it."""
    try:
        return MAINS[tool](argv)
    except SystemExit as done:
        return done.code


def _subcommands(tool: str, capsys) -> set[str]:
    """The subcommands a tool offers, as its own --help lists them (``{fly,run,...}``)."""
    assert _exit_status(tool, ["--help"]) == 0
    (choices,) = set(re.findall(r"\{([a-z,\-]+)\}", capsys.readouterr().out))
    return set(choices.split(","))


def test_the_pages_link_to_something():
    assert len(PAGES) > 10 and len(_relative_links()) > 50


@pytest.mark.parametrize(("page", "target"), _relative_links(),
                         ids=lambda v: v.name if isinstance(v, Path) else v)
def test_every_relative_link_reaches_a_file_and_heading(page, target):
    path, _, anchor = target.partition("#")
    resolved = (page.parent / path).resolve() if path else page
    assert resolved.is_file(), f"{page.relative_to(ROOT)} links to {target}, which is no file"
    if anchor:
        assert anchor in _anchors(resolved), f"{page.relative_to(ROOT)} links to {target}: no such heading"


def test_the_readme_opens_with_the_two_commands():
    readme = (ROOT / "README.md").read_text()
    first_block = re.search(r"```sh\n(.*?)```", readme, flags=re.S).group(1)
    assert [line.split("#")[0].strip() for line in first_block.splitlines()] == ["make demo", "make test"]
    assert re.findall(r"^## .*", readme, flags=re.M)[0] == "## Two commands"


def test_every_make_target_of_the_command_map_is_in_the_makefile():
    makefile = (ROOT / "Makefile").read_text()
    targets = [words[1] for words in _command_map() if words[0] == "make"]
    assert {"demo", "test"} <= set(targets)
    for target in targets:
        assert re.search(rf"^{re.escape(target)}:", makefile, flags=re.M), f"make {target} is no target"


@pytest.mark.parametrize("tool", ["skysim", "epds"])
def test_the_command_map_names_every_command_and_each_parses(tool, capsys):
    named = [words[1] for words in _command_map() if words[0] == tool]
    assert sorted(named) == sorted(_subcommands(tool, capsys)), "the README's command map and the CLI differ"
    for command in named:
        assert _exit_status(tool, [command, "--help"]) == 0, f"{tool} {command} --help failed"
        assert f"usage: {tool} {command}" in capsys.readouterr().out


def test_the_command_table_names_every_command(capsys):
    table = (ROOT / "docs" / "commands.md").read_text()
    for tool in MAINS:
        for command in _subcommands(tool, capsys):
            assert f"| `{tool} {command}" in table, f"docs/commands.md lacks {tool} {command}"
