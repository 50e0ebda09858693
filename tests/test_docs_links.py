"""Every relative link in the README and in docs/ leads somewhere.

A link is checked the way a code host renders it: the path is taken relative to the file
that holds it and must exist inside the repository; a ``#fragment`` must name a heading of
the target Markdown file (GitHub's heading slugs) or an explicit ``<a id=...>`` anchor.
Links with a scheme (``https:``, ``mailto:``) are not followed; code (fenced blocks and
inline spans) holds no links.
"""

from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parent.parent

_FENCE = re.compile(r"^\s{0,3}(`{3,}|~{3,})")
_INLINE_CODE = re.compile(r"(`+)(?:(?!\1).)+?\1")
# [text](target) and ![alt](target); target optionally in <...>, optionally with a "title"
_INLINE_LINK = re.compile(
    r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*(<[^>]*>|[^\s()]*(?:\([^\s()]*\)[^\s()]*)*)(?:\s+\"[^\"]*\")?\s*\)"
)
_REFERENCE_DEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*(<[^>]*>|\S+)")
_HEADING = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$")
_HTML_ANCHOR = re.compile(r"<a\s+(?:[^>]*\s)?(?:id|name)\s*=\s*[\"']([^\"']+)[\"']", re.IGNORECASE)
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def _prose_lines(text: str) -> list[tuple[int, str]]:
    """The lines outside fenced code blocks, numbered from 1, with inline code removed."""
    lines: list[tuple[int, str]] = []
    fence: str | None = None
    for number, line in enumerate(text.splitlines(), start=1):
        match = _FENCE.match(line)
        if fence is None and match:
            fence = match.group(1)[0] * len(match.group(1))
            continue
        if fence is not None:
            if match and match.group(1).startswith(fence):
                fence = None
            continue
        lines.append((number, _INLINE_CODE.sub("", line)))
    return lines


def heading_slug(text: str) -> str:
    """The anchor a code host gives a heading: GitHub's rule (github-slugger).

    Inline links keep their text, emphasis and code marks go, then everything but letters,
    digits, underscores, hyphens and spaces is dropped, the rest lower-cased, and every
    space becomes a hyphen (so ``a — b`` gives ``a--b``).
    """
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", text)
    text = re.sub(r"<[^>]+>", "", text)
    text = text.replace("`", "").replace("*", "")
    text = re.sub(r"[^\w\- ]", "", text.strip().lower())
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """Every fragment that leads into the Markdown file ``path``."""
    text = path.read_text(encoding="utf-8")
    found: set[str] = set()
    counts: dict[str, int] = {}
    fence: str | None = None
    for line in text.splitlines():
        match = _FENCE.match(line)
        if fence is None and match:
            fence = match.group(1)[0] * len(match.group(1))
            continue
        if fence is not None:
            if match and match.group(1).startswith(fence):
                fence = None
            continue
        found.update(_HTML_ANCHOR.findall(line))
        heading = _HEADING.match(line)
        if heading:
            slug = heading_slug(heading.group(2))
            seen = counts.get(slug, 0)
            counts[slug] = seen + 1
            found.add(slug if seen == 0 else f"{slug}-{seen}")
    return found


def link_targets(path: Path) -> list[tuple[int, str]]:
    """Every link target in the Markdown file ``path``, with its line number."""
    targets: list[tuple[int, str]] = []
    for number, line in _prose_lines(path.read_text(encoding="utf-8")):
        for match in _INLINE_LINK.finditer(line):
            targets.append((number, match.group(1)))
        definition = _REFERENCE_DEF.match(line)
        if definition:
            targets.append((number, definition.group(1)))
    return [(number, target.strip("<>")) for number, target in targets]


def broken_links(path: Path, root: Path) -> list[str]:
    """The links of ``path`` that do not resolve inside ``root``, each as 'FILE:LINE: why'."""
    problems: list[str] = []
    where = path.relative_to(root)
    for number, target in link_targets(path):
        if not target or _SCHEME.match(target):
            continue
        file_part, _, fragment = target.partition("#")
        destination = (path.parent / unquote(file_part)).resolve() if file_part else path
        if not destination.is_relative_to(root):
            problems.append(f"{where}:{number}: {target!r} leads out of the repository")
            continue
        if not destination.exists():
            problems.append(
                f"{where}:{number}: {target!r}: no such file {destination.relative_to(root)}"
            )
            continue
        if fragment and destination.suffix == ".md":
            if unquote(fragment).lower() not in anchors(destination):
                problems.append(
                    f"{where}:{number}: {target!r}: no heading or anchor "
                    f"#{fragment} in {destination.relative_to(root)}"
                )
    return problems


def documentation_files(root: Path) -> list[Path]:
    """README.md and every Markdown file under docs/."""
    return [root / "README.md", *sorted((root / "docs").rglob("*.md"))]


@pytest.mark.parametrize("path", documentation_files(ROOT), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(path: Path) -> None:
    assert broken_links(path, ROOT) == []


def test_the_readme_leads_to_the_manual() -> None:
    readme_links = [target for _, target in link_targets(ROOT / "README.md")]
    assert "docs/index.md" in readme_links
    index_links = {
        target.partition("#")[0] for _, target in link_targets(ROOT / "docs" / "index.md")
    }
    for page in sorted((ROOT / "docs").glob("*.md")):
        if page.name != "index.md":
            assert page.name in index_links, f"docs/index.md does not list {page.name}"


def _write(root: Path, name: str, text: str) -> Path:
    path = root / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def test_a_link_to_a_missing_file_is_reported(tmp_path: Path) -> None:
    _write(tmp_path, "docs/there.md", "# There\n")
    page = _write(tmp_path, "README.md", "See [there](docs/there.md) and\n[gone](docs/gone.md).\n")
    assert broken_links(page, tmp_path) == [
        "README.md:2: 'docs/gone.md': no such file docs/gone.md"
    ]


def test_a_link_to_a_missing_heading_is_reported(tmp_path: Path) -> None:
    _write(tmp_path, "docs/model.md", "# The model\n\n## Eq. 7: the robot's impedance\n")
    page = _write(
        tmp_path,
        "README.md",
        "[ok](docs/model.md#eq-7-the-robots-impedance) [bad](docs/model.md#eq-8)\n",
    )
    assert broken_links(page, tmp_path) == [
        "README.md:1: 'docs/model.md#eq-8': no heading or anchor #eq-8 in docs/model.md"
    ]


def test_a_fragment_into_the_same_file_is_checked(tmp_path: Path) -> None:
    page = _write(tmp_path, "README.md", "# Set-up\n\n[up](#set-up) [down](#safety)\n")
    assert broken_links(page, tmp_path) == [
        "README.md:3: '#safety': no heading or anchor #safety in README.md"
    ]


def test_a_link_out_of_the_repository_is_reported(tmp_path: Path) -> None:
    repo = tmp_path / "repo"
    _write(tmp_path, "shared/paper.md", "# Paper\n")
    page = _write(repo, "README.md", "[the paper](../shared/paper.md)\n")
    assert broken_links(page, repo) == [
        "README.md:1: '../shared/paper.md' leads out of the repository"
    ]


def test_links_in_code_and_absolute_addresses_are_not_checked(tmp_path: Path) -> None:
    page = _write(
        tmp_path,
        "README.md",
        "```sh\necho [x](missing.md)\n```\n"
        "Inline `[y](missing.md)` code, and [a site](https://example.org/missing.md).\n",
    )
    assert broken_links(page, tmp_path) == []


def test_headings_get_the_code_hosts_slugs(tmp_path: Path) -> None:
    page = _write(
        tmp_path,
        "page.md",
        "# `wallguard sim` — closed-loop simulation\n## Safety and limitations\n"
        '## Notes\n## Notes\n```\n# not a heading\n```\n<a id="custom"></a>\n',
    )
    assert anchors(page) == {
        "wallguard-sim--closed-loop-simulation",
        "safety-and-limitations",
        "notes",
        "notes-1",
        "custom",
    }


def test_images_and_reference_definitions_are_checked(tmp_path: Path) -> None:
    page = _write(tmp_path, "README.md", "![figure](fig.png)\n\n[ref]: docs/nothing.md\n")
    assert broken_links(page, tmp_path) == [
        "README.md:1: 'fig.png': no such file fig.png",
        "README.md:3: 'docs/nothing.md': no such file docs/nothing.md",
    ]
