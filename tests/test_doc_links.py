"""Every relative link and image in README.md and docs/**/*.md points at a file or folder that
exists (web links are not checked), and every #anchor into a markdown page names one of its
headings (as GitHub makes heading anchors)."""
from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote

ROOT = Path(__file__).resolve().parents[1]

INLINE = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
"""[text](target), ![alt](src), with an optional "title"."""
REFERENCE = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s.*)?$", re.M)
"""[label]: target"""
HTML = re.compile(r"""<(?:img|a)\b[^>]*?\b(?:src|href)\s*=\s*["']([^"']+)["']""", re.I)
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
CODE = re.compile(r"`[^`\n]*`")
SKIP = ("http://", "https://", "mailto:", "#")
HEADING = re.compile(r"^#{1,6}[ \t]+(.+?)[ \t#]*$", re.M)


def markdown_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("**/*.md"))]


def targets(text: str) -> list[str]:
    """The link and image targets of a markdown text, code blocks and code spans left out."""
    text = CODE.sub("", FENCE.sub("", text))
    return [m.group(1) for pattern in (INLINE, REFERENCE, HTML) for m in pattern.finditer(text)]


def broken_links(path: Path) -> list[str]:
    out = []
    for target in targets(path.read_text(encoding="utf-8")):
        if target.startswith(SKIP):
            continue
        local = unquote(target.split("#", 1)[0].split("?", 1)[0])
        resolved = (ROOT / local.lstrip("/")) if local.startswith("/") else (path.parent / local)
        if not resolved.exists():
            out.append(target)
    return out


def anchors(text: str) -> set[str]:
    """The anchors GitHub gives a page's headings: lower case, punctuation dropped, spaces as
    hyphens, a repeated one suffixed -1, -2, ..."""
    seen: dict[str, int] = {}
    out = set()
    for m in HEADING.finditer(FENCE.sub("", text)):
        slug = re.sub(r"[^\w\- ]", "", m.group(1).strip().lower()).replace(" ", "-")
        out.add(f"{slug}-{seen[slug]}" if slug in seen else slug)
        seen[slug] = seen.get(slug, 0) + 1
    return out


def broken_anchors(path: Path) -> list[str]:
    """Links of `path` to #anchors (in itself or another markdown page) that name no heading."""
    out = []
    for target in targets(path.read_text(encoding="utf-8")):
        if target.startswith(SKIP[:3]) or "#" not in target:
            continue
        local, anchor = target.split("#", 1)
        page = (path.parent / unquote(local)) if local else path
        if page.suffix == ".md" and page.is_file() and unquote(anchor) not in anchors(page.read_text(encoding="utf-8")):
            out.append(target)
    return out


def test_the_parser_finds_links_and_skips_code():
    text = ('see [a](docs/a.md#x) and ![fig](figures/b.png "B") and [r]\n\n[r]: c.md\n'
            '<img src="d.png" width=3> `[not](e.md)`\n```\n[no](f.md)\n```\n[web](https://x.y) [here](#top)')
    assert targets(text) == ["docs/a.md#x", "figures/b.png", "https://x.y", "#top", "c.md", "d.png"]


def test_every_relative_link_and_image_resolves():
    files = markdown_files()
    assert len(files) >= 2  # README.md and docs/api.md at least
    broken = {str(p.relative_to(ROOT)): links for p in files if (links := broken_links(p))}
    assert not broken, f"links to files that do not exist: {broken}"


def test_a_missing_file_is_reported(tmp_path):
    (tmp_path / "there.png").write_bytes(b"")
    page = tmp_path / "page.md"
    page.write_text("![ok](there.png) [ok too](there.png#a) ![gone](missing.png) [gone](sub/none.md#b)\n")
    assert broken_links(page) == ["missing.png", "sub/none.md#b"]


def test_every_anchor_names_a_heading():
    broken = {str(p.relative_to(ROOT)): links for p in markdown_files() if (links := broken_anchors(p))}
    assert not broken, f"links to headings that do not exist: {broken}"


def test_anchors_follow_the_heading_text(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("# The paper's own terrain: `vsloco study paper`\n## Eq. 21-22 (the target)\n## Notes\n## Notes\n"
                    "```\n# not a heading\n```\n[a](#notes-1) [b](#eq-21-22-the-target) [c](#not-a-heading) [d](#notes-2)\n")
    assert anchors(page.read_text()) == {"the-papers-own-terrain-vsloco-study-paper", "eq-21-22-the-target",
                                         "notes", "notes-1"}
    assert broken_anchors(page) == ["#not-a-heading", "#notes-2"]
