"""Report tables: numeric columns right, text left, in both formats; other tools' Markdown tables
are read into the same tables; folded rows sit behind <details>; tables scroll in their own box."""

from __future__ import annotations

import re

from gcmp.report_page import Html, Table, is_number, markdown_blocks, render_html, render_markdown

RAMP_MD = """## Components (paper Table 4)

| planner | plain retrieval % | plain success % |
|---|---:|---:|
| RAMP (full) | 100.0 | 66.7 (2/3) |
| w/o CR | 90.5 | – |

```yaml
| not: a table |
|---|
```
"""


def test_numeric_cells_and_text_cells():
    for cell in ["12.5", "1,024", "40%", "12 s", "3 min 05 s", "1 h 02 min", "50.0 (2/4)", "66.7 (66.7)", "–",
                 "**100.0 (3/3)**", "-"]:
        assert is_number(cell), cell
    for cell in ["test_l2_combos", "w/o CR", "λ=0", "36 scenes", "name-only", "**average**"]:
        assert not is_number(cell), cell


def test_markdown_tables_of_other_tools_become_tables_with_text_columns_left():
    blocks = markdown_blocks(RAMP_MD)
    tables = [b for b in blocks if isinstance(b, Table)]
    assert len(tables) == 1  # the fenced block is left alone
    assert tables[0].headers == ["planner", "plain retrieval %", "plain success %"]
    assert tables[0].rows[1] == ["w/o CR", "90.5", "–"]
    md = render_markdown(blocks)
    assert "|---|---:|---:|" in md and "| not: a table |" in md
    page = render_html(blocks, "t")
    assert "<td class='txt'>RAMP (full)</td><td>100.0</td><td>66.7 (2/3)</td>" in page
    assert page.count("<div class='scroll'><table>") == 1


def test_folded_rows_sit_behind_details_in_both_formats():
    rows = [[f"r{i}", str(10 - i)] for i in range(5)]
    table = Table("Big", ["name", "n"], rows, fold_after=2, fold_label="3 more names")
    blocks = ["# t", "", table, Html("*md only*\n", "<p id='only-html'></p>")]
    md, page = render_markdown(blocks), render_html(blocks, "t")
    for text in (md, page):
        shown, hidden = text.split("3 more names")
        assert "r1" in shown and "r2" not in shown and "r4" in hidden
    assert "<details><summary>3 more names</summary>" in page and "<p id='only-html'></p>" in page
    assert "*md only*" in md and "only-html" not in md
    # Identifiers in headers may break after "_" in a narrow window.
    wide = render_html([Table("", ["no_target_acc"], [["1"]])], "t")
    assert re.search(r"<th>no_<wbr>target_<wbr>acc</th>", wide)
