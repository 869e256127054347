"""The design the code cites is in the repo: every `DESIGN §n` points at a section of docs/design.md."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_design_citation_points_at_a_section_of_docs_design():
    headings = re.findall(r"^#{2,3} (\d+(?:\.\d+)?)[ .]", (ROOT / "docs" / "design.md").read_text(), re.M)
    sections = set(headings)
    assert {"2.3", "2.4", "3.3", "9"} <= sections
    files = [*ROOT.glob("*/**/*.py"), ROOT / "README.md"]
    cited = set()
    for path in files:
        if ".venv" in path.parts:
            continue
        for group in re.findall(r"(?:DESIGN )?§(\d+(?:\.\d+)?(?:[-, ]+(?:§)?\d+(?:\.\d+)?)*)", path.read_text()):
            cited.update(re.findall(r"\d+(?:\.\d+)?", group))
    assert cited, "no citations found"
    missing = sorted(c for c in cited if c not in sections)
    assert not missing, f"cited but not in docs/design.md: {missing}"
