"""The documentation cannot rot: its Python examples run, its shell one-liners print what it says, its links resolve.

Every ```python block of README.md and docs/*.md is executed, each file's
blocks in order in one fresh namespace, from the repository root, with
``tempfile`` pointed at a temporary folder (examples that write files write
under ``tempfile.mkdtemp()``).  A ``python -c "..."`` line of a ```bash block
followed by a ``# <output>`` line must print that output.
"""

from __future__ import annotations

import importlib
import re
import subprocess
import sys
import tempfile

import pytest

from conftest import BLOCK_OUTPUT, ROOT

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


PY_PAGES = [p for p in PAGES if blocks(p, "python")]


@pytest.mark.parametrize("page", PY_PAGES, ids=[str(p.relative_to(ROOT)) for p in PY_PAGES])
def test_python_examples_run(page, monkeypatch, tmp_path, capsys):
    code = blocks(page, "python")
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    ns: dict = {"__name__": f"doc_{page.stem}"}
    for i, body in enumerate(code):
        exec(compile(body, f"{page.name} (python block {i + 1})", "exec"), ns)
        BLOCK_OUTPUT[body] = capsys.readouterr().out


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


#: Dotted names in the docs that are not Python objects: the structures' entry-point group.
NOT_OBJECTS = {"robust_phri.structures"}


def _resolve(dotted: str):
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for name in parts[i:]:
            obj = getattr(obj, name)
        return obj
    raise ModuleNotFoundError(dotted)


@pytest.mark.parametrize("page", PAGES, ids=IDS)
def test_module_paths_in_the_text_exist(page):
    """Every ``robust_phri.x.y`` and ``robust_phri/x/y.py`` the prose names is there (code blocks run above)."""
    text = _BLOCK.sub("", page.read_text(encoding="utf-8"))
    for dotted in set(re.findall(r"\brobust_phri(?:\.\w+)+", text)) - NOT_OBJECTS:
        try:
            _resolve(dotted)
        except (ImportError, AttributeError) as exc:
            pytest.fail(f"{page.name}: {dotted} does not exist ({exc})")
    for path in set(re.findall(r"\brobust_phri/[\w/]+\.py", text)):
        assert (ROOT / path).is_file(), f"{page.name}: {path} does not exist"


_JSON_CLAIM = re.compile(r'"(\w+)": (true|false|null|-?\d[\d.e+-]*?(?:\.\.\.)?)(?=,|:|$|\s)')


def _json_commands(page):
    out = []
    for body in blocks(page, "bash"):
        lines = body.splitlines()
        for line, nxt in zip(lines, lines[1:] + [""]):
            if line.startswith("robust-phri ") and line.rstrip().endswith("--json") and nxt.startswith("# "):
                out.append((line.split()[1:], dict(_JSON_CLAIM.findall(nxt))))
    return out


JSON_COMMANDS = [(p, argv, claims) for p in PAGES for argv, claims in _json_commands(p)]


@pytest.mark.parametrize("page, argv, claims", JSON_COMMANDS,
                         ids=[f"{p.relative_to(ROOT)}:{i}" for i, (p, _, _) in enumerate(JSON_COMMANDS)])
def test_json_commands_print_what_the_page_says(page, argv, claims):
    import json

    run = subprocess.run([sys.executable, "-m", "robust_phri", *argv], cwd=ROOT, capture_output=True, text=True)
    got = json.loads(run.stdout)
    assert claims
    for key, said in claims.items():
        value = json.dumps(got[key])
        if said.endswith("..."):
            assert value.startswith(said[:-3]), (key, value, said)
        else:
            assert value == said, (key, value, said)


def test_public_api_resolves_and_import_stays_light():
    """Every name of ``robust_phri.__all__`` exists; ``import robust_phri`` loads neither matplotlib nor the conic solver."""
    import robust_phri as rp

    for name in rp.__all__:
        assert getattr(rp, name) is not None, name
    code = "import sys, robust_phri; print(sorted(m for m in ('matplotlib', 'clarabel') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
