"""The docs stand alone: nothing a user reads cites a file outside this project (issue #12 §8).

The model reference is docs/model.md; its sections are cited as "docs/model.md §N".
"""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCANNED = [ROOT / "src", ROOT / "docs", ROOT / "README.md"]
SUFFIXES = {".py", ".md", ".toml", ".html", ".js", ".css", ".txt"}
STILL_CITING_MODEL_MD: set[str] = set()


def _files():
    for base in SCANNED:
        paths = [base] if base.is_file() else base.rglob("*")
        for path in paths:
            if path.is_file() and path.suffix in SUFFIXES and "__pycache__" not in path.parts:
                yield path


def test_nothing_cites_model_md_outside_the_allow_list():
    citing = {
        str(p.relative_to(ROOT)) for p in _files() if "MODEL.md" in p.read_text(errors="replace")
    }
    assert citing <= STILL_CITING_MODEL_MD, sorted(citing - STILL_CITING_MODEL_MD)


def test_every_cited_section_of_docs_model_md_exists():
    model = (ROOT / "docs" / "model.md").read_text()
    sections = set(re.findall(r"^## (\d+)\. ", model, flags=re.M))
    cited = {}
    for path in _files():
        for n in re.findall(r"docs/model\.md §(\d+)", path.read_text(errors="replace")):
            cited.setdefault(n, path.relative_to(ROOT))
    assert cited, "nothing cites docs/model.md §N: the test would check nothing"
    missing = {n: str(p) for n, p in cited.items() if n not in sections}
    assert not missing, f"cited sections missing from docs/model.md: {missing}"
