"""Every ``docs/...`` file a module docstring, README or doc cites is in the repository."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CITED = re.compile(r"docs/[A-Za-z0-9_.-]+\.(?:md|png|json)")


def test_cited_docs_exist() -> None:
    sources = [*ROOT.glob("graspd/**/*.py"), ROOT / "README.md", *ROOT.glob("docs/*.md")]
    cited = {(src.relative_to(ROOT), ref) for src in sources
             for ref in CITED.findall(src.read_text(encoding="utf-8"))}
    assert cited, "the pattern finds the citations"
    missing = sorted(f"{src}: {ref}" for src, ref in cited if not (ROOT / ref).is_file())
    assert not missing, missing


def test_the_daemon_and_rpc_cite_nothing_outside_the_repository() -> None:
    outside = re.compile(r"DESIGN section|daemon-conventions")
    files = [*ROOT.glob("graspd/daemon/*.py"), *ROOT.glob("graspd/rpc/*.py"),
             ROOT / "graspd/errors.py", ROOT / "graspd/cli/ctl.py",
             ROOT / "docs/socket-protocol.md"]
    assert not [str(f) for f in files if outside.search(f.read_text(encoding="utf-8"))]
