"""Write the tutorials of ``docs/tutorials/`` as Jupyter notebooks in ``notebooks/``.

One source: each tutorial page is Markdown whose ```python blocks become code cells and whose
prose becomes Markdown cells, so the notebooks and the documentation site never disagree.
``python tools/notebooks.py`` rewrites them; the test suite checks they are current and runs
every one of them.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parents[1]
TUTORIALS = ROOT / "docs" / "tutorials"
NOTEBOOKS = ROOT / "notebooks"
_BLOCK = re.compile(r"^```python\n(.*?)^```\n", re.S | re.M)


def notebook_from_markdown(text: str) -> nbformat.NotebookNode:
    """A notebook whose cells alternate the page's prose and its Python blocks."""
    cells = []
    position = 0
    for match in _BLOCK.finditer(text):
        prose = text[position : match.start()].strip()
        if prose:
            cells.append(nbformat.v4.new_markdown_cell(prose))
        cells.append(nbformat.v4.new_code_cell(match.group(1).rstrip("\n")))
        position = match.end()
    rest = text[position:].strip()
    if rest:
        cells.append(nbformat.v4.new_markdown_cell(rest))
    for i, cell in enumerate(cells):  # stable ids: the same page gives the same file
        cell["id"] = f"cell-{i}"
    nb = nbformat.v4.new_notebook(cells=cells)
    nb.metadata = {
        "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
        "language_info": {"name": "python"},
    }
    return nb


def rendered() -> dict[Path, str]:
    """The notebook file of every tutorial page and its text."""
    out = {}
    for page in sorted(TUTORIALS.glob("*.md")):
        nb = notebook_from_markdown(page.read_text(encoding="utf-8"))
        out[NOTEBOOKS / f"{page.stem}.ipynb"] = nbformat.writes(nb) + "\n"
    return out


def main() -> int:
    NOTEBOOKS.mkdir(exist_ok=True)
    for path, text in rendered().items():
        path.write_text(text, encoding="utf-8")
        print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
