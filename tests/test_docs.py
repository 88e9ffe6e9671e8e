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


def _readme_commands() -> list[str]:
    """Every command of the README's shell blocks, one per ``&&``, comments dropped."""
    readme = (ROOT / "README.md").read_text()
    commands = []
    for block in re.findall(r"```sh\n(.*?)```", readme, flags=re.S):
        for line in block.splitlines():
            commands += [part.strip() for part in line.split("#")[0].split("&&") if part.strip()]
    return commands


def test_every_command_of_the_readme_is_run_here_or_by_the_wheel_check(tmp_path, monkeypatch, capsys):
    """What the README tells a user to type works: ``make`` targets resolve (``make test`` is
    this suite; the demo's recipe is what the wheel check flies), the install lines are the
    ones ``.ci/wheel-check`` runs on a fresh venv (torch pinned as pyproject pins it), and the
    ``skysim`` line runs here, from a folder outside the checkout."""
    import shutil
    import subprocess

    commands = _readme_commands()
    wheel_check = (ROOT / ".ci" / "wheel-check").read_text()
    pyproject = (ROOT / "pyproject.toml").read_text()
    ran = []
    for command in commands:
        words = command.split()
        if words[0] == "make":
            if shutil.which("make"):
                dry = subprocess.run(["make", "-n", *words[1:]], cwd=ROOT, capture_output=True, text=True)
                assert dry.returncode == 0, f"{command}: {dry.stderr}"
            assert re.search(rf"^{re.escape(words[1])}:", (ROOT / "Makefile").read_text(), flags=re.M)
        elif words[0].startswith("python3") and words[1:3] == ["-m", "venv"]:
            assert '-m venv "$work/venv"' in wheel_check
        elif words[0] in (".", "source", "cd"):
            continue
        elif words[:2] == ["pip", "install"] and words[2].startswith("torch=="):
            assert f'"{words[2]}"' in pyproject, f"the README installs {words[2]}, pyproject pins another"
            assert "download.pytorch.org/whl/cpu" in words[-1]
        elif words[:2] == ["pip", "install"]:
            assert words[2:] == ["."] and "pip wheel . --no-deps" in wheel_check and 'pip install --quiet "$wheel"' in wheel_check
        elif words[0] in MAINS:
            monkeypatch.chdir(tmp_path)
            assert _exit_status(words[0], words[1:]) == 0, command
            assert "delivered" in capsys.readouterr().out
            ran.append(command)
        else:
            raise AssertionError(f"the README's command {command!r} is checked nowhere; add it here")
    assert ran == ["skysim run demo"] and "skysim\" run demo" in wheel_check


def _named_in_code(text: str) -> set[str]:
    spans = re.findall(r"`([^`\n]+)`", re.sub(r"```.*?```", "", text, flags=re.S))
    return {name.rstrip(".") for span in spans
            for name in re.findall(r"\b(?:epds|skysim)\.[A-Za-z_][\w.]*", span)}


_RESOLVE = """
import importlib, sys

def resolves(dotted):
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            found = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attribute in parts[cut:]:
            if not hasattr(found, attribute):
                return False
            found = getattr(found, attribute)
        return True
    return False

print("\\n".join(name for name in sys.argv[1:] if not resolves(name)))
"""
"""A dotted name is a module, or an attribute reached from the longest module it starts with;
checked in a process of its own, since importing a module may register things (the gym's
physics backend) that other tests must not see."""


def test_every_module_and_name_the_pages_give_exists():
    """A module moved or a name renamed leaves no page pointing at what is gone."""
    import subprocess
    import sys

    named = set().union(*(_named_in_code(page.read_text()) for page in [*PAGES, ROOT / "ARCHITECTURE.md"]))
    assert len(named) > 40
    gone = "epds.definitions.NoSuchName"
    done = subprocess.run([sys.executable, "-c", _RESOLVE, *sorted(named), gone], cwd=ROOT, capture_output=True,
                          text=True, check=True)
    assert done.stdout.split() == [gone]


def _architecture_tree() -> set[str]:
    """The paths the tree of ARCHITECTURE.md names: folders at the margin, entries indented under them."""
    block = (ROOT / "ARCHITECTURE.md").read_text().split("## The tree", 1)[1].split("```")[1]
    named, parents = set(), {}
    for line in block.splitlines():
        match = re.match(r"( *)(\S+)", line)
        if not match or not re.fullmatch(r"[\w/.]+", match.group(2)) or not match.group(2).endswith(("/", ".py")):
            continue
        depth, name = len(match.group(1)), match.group(2)
        if depth % 2 or (depth and depth - 2 not in parents):
            continue
        path = (parents[depth - 2] if depth else "") + name
        named.add(path.rstrip("/"))
        if name.endswith("/"):
            parents[depth] = path
    return named


def test_the_architecture_tree_names_every_package_and_only_what_exists():
    named = _architecture_tree()
    assert {"epds/core/config.py", "epds/network", "skysim/flight", "epds/experiments/report"} <= named
    assert sorted(p for p in named if not (ROOT / p).exists()) == []
    packages = {p.parent.relative_to(ROOT).as_posix() for top in ("epds", "skysim")
                for p in (ROOT / top).rglob("__init__.py") if "_shipped" not in p.parts}
    assert sorted(packages - named - {"epds", "skysim"}) == []
    core = {p.relative_to(ROOT).as_posix() for p in (ROOT / "epds" / "core").glob("*.py") if p.name != "__init__.py"}
    assert sorted(core - named) == []
