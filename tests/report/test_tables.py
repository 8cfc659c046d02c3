"""Tables: the best value in bold and the second underlined, in every rendering."""

from __future__ import annotations

from collabmarl.report.tables import Cell, Table, rank, to_html, to_latex, to_markdown


def test_best_bold_second_underlined_in_all_three_renderings():
    table = Table("cap", ["Metric", "Algorithm", "t"])
    cells = [Cell("0.20", value=0.2), Cell("0.90", "[0.8, 1.0]", value=0.9),
             Cell("0.50", value=0.5)]  # fmt: skip
    rank(cells, lower_is_better=False)
    for name, cell in zip("abc", cells, strict=True):
        table.rows.append([Cell("S2 IQM"), Cell(name), cell])
    md, tex, page = to_markdown(table), to_latex(table), to_html(table)
    assert "| S2 IQM | b | **0.90** [0.8, 1.0] |" in md and "| c | <u>0.50</u> |" in md
    assert r"\textbf{0.90} {\scriptsize [0.8, 1.0]}" in tex and r"\underline{0.50}" in tex
    assert "<b>0.90</b>" in page and "<u>0.50</u>" in page and "<b>0.20" not in page
    gap = [Cell("0.20", value=0.2), Cell("0.90", value=0.9), Cell("0.20", value=0.2000001)]
    rank(gap, lower_is_better=True)
    assert [c.rank for c in gap] == [1, 2, 1]  # equal at the printed precision: a tie
