"""The documentation stays true to the code: the CLI reference is the parsers' own, and every
relative link in README.md and docs/*.md leads to a file (and heading) that exists."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from missionplan.frontends.cli import docs as docs_cli
from tests.conftest import ROOT

DOCS = ROOT / "docs"
MARKDOWN = [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]

_FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
_CODE = re.compile(r"`[^`\n]*`")
_LINK = re.compile(r"!?\[[^\]\n]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def _prose(text: str) -> str:
    """The text without code blocks and inline code, where brackets are not links."""
    return _CODE.sub("", _FENCE.sub("", text))


def _anchors(path: Path) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens, repeats numbered."""
    seen: dict[str, int] = {}
    anchors = set()
    for line in _FENCE.sub("", path.read_text(encoding="utf-8")).splitlines():
        m = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        slug = re.sub(r"[^\w\- ]", "", m.group(1).lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        anchors.add(slug if n == 0 else f"{slug}-{n}")
    return anchors


def broken_links(path: Path, text: str | None = None) -> list[str]:
    """Each relative link in a Markdown file whose file, or heading in it, does not exist."""
    text = path.read_text(encoding="utf-8") if text is None else text
    broken = []
    for target in _LINK.findall(_prose(text)):
        if re.match(r"[a-z][a-z0-9+.-]*:", target, re.I):  # https:, mailto: ...
            continue
        file_part, _, fragment = target.partition("#")
        dest = (path.parent / file_part).resolve() if file_part else path
        if not dest.exists():
            broken.append(f"{path.relative_to(ROOT)}: {target} (no such file)")
        elif fragment and dest.suffix == ".md" and fragment not in _anchors(dest):
            broken.append(f"{path.relative_to(ROOT)}: {target} (no such heading in {dest.name})")
    return broken


def test_cli_reference_is_current() -> None:
    current = (DOCS / "cli.md").read_text(encoding="utf-8") if (DOCS / "cli.md").exists() else ""
    assert current == docs_cli.render(), (
        "docs/cli.md differs from the parsers: run `python -m missionplan.frontends.cli.docs` and commit docs/cli.md"
    )


def test_cli_reference_does_not_depend_on_the_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "40")
    narrow = docs_cli.render()
    monkeypatch.setenv("COLUMNS", "250")
    assert docs_cli.render() == narrow


def test_cli_reference_lists_every_option_of_every_command() -> None:
    text = docs_cli.render()
    for prog, build in docs_cli.COMMANDS:
        section = text.split(f"## `{prog}`\n", 1)[1].split("\n## ", 1)[0]
        for action in build()._actions:
            for option in action.option_strings:
                if option not in ("-h", "--help"):
                    assert f"`{option}`" in section, f"{prog} {option} is missing from the reference"


def test_cli_reference_covers_the_commands_the_cli_dispatches() -> None:
    source = (ROOT / "missionplan" / "frontends" / "cli" / "command.py").read_text(encoding="utf-8")
    dispatched = set(re.findall(r'args\[0\] == "([\w-]+)"', source))
    assert dispatched, "the CLI's dispatch has changed shape: update this test"
    documented = {prog.split()[1] for prog, _ in docs_cli.COMMANDS if " " in prog}
    assert documented == dispatched


def test_machine_dependent_defaults_are_written_as_what_they_mean(monkeypatch: pytest.MonkeyPatch) -> None:
    import missionplan.batch.engines as engines

    monkeypatch.setattr(engines, "default_workers", lambda: 97)
    text = docs_cli.render()
    assert "97" not in text.split("## `missionplan batch`", 1)[1].split("\n## ", 1)[0]
    assert "this machine's CPUs" in text


def test_link_checker_finds_a_broken_link() -> None:
    readme = ROOT / "README.md"
    text = "[ok](docs/cli.md) [gone](docs/no-such-file.md) [bad heading](docs/cli.md#no-such-heading) `[x](nope.md)`"
    assert broken_links(readme, text) == [
        "README.md: docs/no-such-file.md (no such file)",
        "README.md: docs/cli.md#no-such-heading (no such heading in cli.md)",
    ]


@pytest.mark.parametrize("path", MARKDOWN, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_point_to_existing_files(path: Path) -> None:
    assert broken_links(path) == []
