"""The documentation cannot rot: its Python examples run, its shell one-liners print what it says, its links resolve.

Every ```python block of README.md and docs/*.md is executed, each file's
blocks in order in one fresh namespace, from the repository root, with
``tempfile`` pointed at a temporary folder (examples that write files write
under ``tempfile.mkdtemp()``).  A ``python -c "..."`` line of a ```bash block
followed by a ``# <output>`` line must print that output.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile

import pytest

from conftest import ROOT

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
IDS = [str(p.relative_to(ROOT)) for p in PAGES]

_BLOCK = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
_LINK = re.compile(r"\]\(([^)\s]+)\)")


def blocks(path, language: str) -> list[str]:
    return [body for lang, body in _BLOCK.findall(path.read_text(encoding="utf-8")) if lang == language]


def anchors(path) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to '-'."""
    text = _BLOCK.sub("", path.read_text(encoding="utf-8"))
    heads = re.findall(r"^#+\s+(.*)$", text, re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in heads}


@pytest.mark.parametrize("page", PAGES, ids=IDS)
def test_python_examples_run(page, monkeypatch, tmp_path, capsys):
    code = blocks(page, "python")
    if not code:
        pytest.skip("no Python example")
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    ns: dict = {"__name__": f"doc_{page.stem}"}
    for i, body in enumerate(code):
        exec(compile(body, f"{page.name} (python block {i + 1})", "exec"), ns)
    capsys.readouterr()


def _one_liners(page):
    out = []
    for body in blocks(page, "bash"):
        lines = body.splitlines()
        for line, nxt in zip(lines, lines[1:] + [""]):
            m = re.match(r'python -c "(.*)"$', line.strip())
            if m and nxt.startswith("# "):
                out.append((m.group(1), nxt[2:].strip()))
    return out


ONE_LINERS = [(p, code, want) for p in PAGES for code, want in _one_liners(p)]


@pytest.mark.parametrize("page, code, want", ONE_LINERS,
                         ids=[f"{p.relative_to(ROOT)}:{i}" for i, (p, _, _) in enumerate(ONE_LINERS)])
def test_shell_one_liners_print_what_the_page_says(page, code, want):
    got = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert got.strip() == want


@pytest.mark.parametrize("page", PAGES, ids=IDS)
def test_local_links_resolve(page):
    text = _BLOCK.sub("", page.read_text(encoding="utf-8"))
    for target in _LINK.findall(text):
        if re.match(r"[a-z]+:", target):
            continue  # http(s), mailto
        file, _, anchor = target.partition("#")
        dest = (page.parent / file).resolve() if file else page
        assert dest.exists(), f"{page.name}: link to {target!r}: no such file"
        if anchor:
            assert anchor in anchors(dest), f"{page.name}: link to {target!r}: no such heading"


def test_every_page_is_linked_from_the_readme():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for page in PAGES[1:]:
        assert f"docs/{page.name}" in readme, f"README.md does not link docs/{page.name}"
