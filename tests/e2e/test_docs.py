"""The docs site builds with ``mkdocs build --strict`` and its generated references match the code."""

from __future__ import annotations

import argparse
import html
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from agent.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]
pytest.importorskip("mkdocs", reason="the docs packages: pip install -e '.[docs]'")


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The site built in strict mode (a broken link, anchor or missing page fails the build)."""
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


def _page_text(site: Path, page: str) -> str:
    """A built page as plain text: tags dropped, entities decoded."""
    raw = (site / page / "index.html").read_text(encoding="utf-8")
    return html.unescape(re.sub(r"<[^>]+>", "", raw))


def _all_parsers(p: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
    return [q for a in subs for sub in a.choices.values() for q in (sub, *_all_parsers(sub))]


@pytest.mark.slow
def test_cli_reference_has_every_command_and_option(site: Path) -> None:
    text = _page_text(site, "reference/cli")
    parsers = _all_parsers(build_parser())
    assert len(parsers) > 10
    sections = re.split(r"\n(?=pamcts [a-z-]+(?: [a-z-]+)?¶)", text)
    by_prog = {s.split("¶", 1)[0].strip(): s for s in sections[1:]}
    for p in parsers:
        assert p.prog in by_prog, f"no section for {p.prog}"
        for a in p._actions:
            for flag in a.option_strings:
                if flag not in ("-h", "--help"):
                    assert flag in by_prog[p.prog], f"{p.prog}: {flag} missing"
            if a.choices and not isinstance(a, argparse._SubParsersAction):
                assert all(str(c) in by_prog[p.prog] for c in a.choices), f"{p.prog}: choices of {a.dest}"


def test_wire_reference_has_every_message_and_key(site: Path) -> None:
    import schemas

    text = _page_text(site, "reference/wire")
    for kind, cls in schemas.MESSAGES.items():
        assert schemas.KEY_EXPRS[kind] in text
        for field in cls.model_fields:
            assert field in text, f"{kind}.{field}"


def test_results_and_api_pages_are_built(site: Path) -> None:
    results = (site / "results" / "index.html").read_text(encoding="utf-8")
    figures = sorted(p.name for p in (ROOT / "results" / "figures").glob("*.png"))
    assert figures and all(f'src="figures/{f}"' in results for f in figures)
    assert all((site / "results" / "figures" / f).is_file() for f in figures)
    api = (site / "api" / "index.html").read_text(encoding="utf-8")
    import agent

    missing = [n for n in agent.__all__ if not n.startswith("_") and f'id="agent.{n}"' not in api]
    assert not missing, missing


def _tables(path: Path) -> dict[str, list[list[list[str]]]]:
    """The Markdown tables of a file by section slug (``""``: before the first heading); rows of cells."""
    out: dict[str, list[list[list[str]]]] = {"": []}
    section, table = "", None
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            section, table = re.sub(r"[^\w\s-]", "", line.lstrip("#")).strip().lower().replace(" ", "-"), None
            out.setdefault(section, [])
        elif line.startswith("|"):
            if table is None:
                table = []
                out[section].append(table)
            if set(line) - set("|-: "):
                table.append([c.strip() for c in line.strip().strip("|").split("|")])
        else:
            table = None
    return out


def test_results_readme_tables_are_cut_from_the_full_tables() -> None:
    """Every headline table of results/README.md is a cut (rows, columns) of the table its link names."""
    readme = ROOT / "results" / "README.md"
    text = readme.read_text(encoding="utf-8")
    cuts = re.findall(r"From \[[^\]]+\]\(([\w.]+\.md)(?:#([\w-]+))?\)[^\n]*(?:\n[^\n|]+)*\n\n((?:\|.*\n)+)", text)
    assert len(cuts) >= 5
    for file, section, block in cuts:
        tables = _tables(ROOT / "results" / file)
        full = (tables[section] if section else next(t for t in tables.values() if t))[0]
        cut = [[c.strip() for c in line.strip().strip("|").split("|")] for line in block.splitlines()
               if set(line) - set("|-: ")]
        cols = [full[0].index(h) for h in cut[0]]
        rows = {tuple(r[i] for i in cols) for r in full[1:]}
        for row in cut[1:]:
            assert tuple(row) in rows, f"{file}#{section}: {row[0]} differs from the full table"


def test_readme_is_short_and_its_links_resolve() -> None:
    """README.md stays a five-minute read, and its relative links (and results/README.md's) name real files."""
    readme = ROOT / "README.md"
    assert len(readme.read_text(encoding="utf-8").splitlines()) <= 200
    for page in (readme, ROOT / "results" / "README.md"):
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text(encoding="utf-8")):
            if "://" not in target:
                assert (page.parent / target).exists(), f"{page.relative_to(ROOT)}: {target} does not exist"
