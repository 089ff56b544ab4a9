"""Every relative link in README.md and docs/ (docs/*.md and the study reports in docs/studies/)
points to a file that exists, and a link to a heading of a markdown file names a heading it has
(GitHub's anchors). Pure file reading."""
from __future__ import annotations

import re
import unicodedata
from pathlib import Path
from urllib.parse import unquote

ROOT = Path(__file__).resolve().parents[2]

_FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.S | re.M)
_CODE = re.compile(r"(`+)(?:(?!\1).)+?\1", re.S)
_INLINE = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_REFDEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)", re.M)
_HEADING = re.compile(r"^#{1,6}\s+(.*?)\s*#*\s*$", re.M)


def _strip_code(text: str) -> str:
    return _CODE.sub("", _FENCE.sub("", text))


def anchors(text: str) -> set[str]:
    """GitHub's heading anchors: lower case, markup and punctuation dropped (letters, digits, '-'
    and '_' kept), spaces to '-', a repeated anchor numbered -1, -2, ..."""
    seen: dict[str, int] = {}
    out = set()
    for h in _HEADING.findall(_FENCE.sub("", text)):
        h = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", h).replace("`", "").lower()
        slug = "".join(c for c in h if c in " -_" or unicodedata.category(c)[0] in "LN").replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def broken_links(md: Path) -> list[str]:
    """'FILE: TARGET (why)' for each relative link of md that points nowhere."""
    text = md.read_text(encoding="utf-8")
    body = _strip_code(text)
    bad = []
    for target in _INLINE.findall(body) + _REFDEF.findall(body):
        if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target):  # http:, https:, mailto:
            continue
        path, _, frag = target.partition("#")
        path = unquote(path.split("?")[0])
        dest = md if not path else (md.parent / path)
        if not dest.exists():
            bad.append(f"{md.relative_to(ROOT) if md.is_relative_to(ROOT) else md}: {target} (no such file)")
        elif frag and dest.suffix == ".md" and dest.is_file() and unquote(frag) not in anchors(dest.read_text(encoding="utf-8")):
            bad.append(f"{md.relative_to(ROOT) if md.is_relative_to(ROOT) else md}: {target} (no such heading)")
    return bad


def doc_files() -> list[Path]:
    return [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md")) + sorted((ROOT / "docs" / "studies").glob("*.md"))


def test_every_relative_link_points_to_a_file():
    files = doc_files()
    assert len(files) > 5  # README and the docs pages are found
    bad = [b for f in files for b in broken_links(f)]
    assert not bad, "broken links:\n" + "\n".join(bad)


def test_the_check_finds_a_broken_link(tmp_path):
    (tmp_path / "there.md").write_text("# A heading, with `code`\n\n## Again\n\n## Again\n")
    md = tmp_path / "page.md"
    md.write_text("\n".join([
        "[ok](there.md) and ![ok](there.md#a-heading-with-code) and [ok](there.md#again-1) and [ok](#own)",
        "[missing](nowhere.md) and ![missing picture](img/none.png)",
        "[wrong heading](there.md#no-such-heading)",
        "`[in code](not-checked.md)` and [external](https://example.org/x.md)",
        "```", "[in a fence](not-checked-either.md)", "```",
        "[ref]: missing-ref.md", "", "# Own"]))
    bad = broken_links(md)
    assert sorted(b.split(": ", 1)[1] for b in bad) == [
        "img/none.png (no such file)", "missing-ref.md (no such file)", "nowhere.md (no such file)",
        "there.md#no-such-heading (no such heading)"]
