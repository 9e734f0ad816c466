"""Every protocol's Markdown is built one way: headings, captions, tables, levels."""

from dmirl.experiments.report import Report, level_label, mean_se, table


def test_a_report_is_headings_captions_and_tables_with_blank_lines_between():
    doc = Report("Title").paragraph("Some text.")
    doc.table(["a", "b"], [[1, "x"], ["", 2.5]], caption="A table:")
    assert str(doc) == ("# Title\n\nSome text.\n\nA table:\n\n| a | b |\n|---|---|\n"
                        "| 1 | x |\n|  | 2.5 |\n")
    assert table(["one"], []) == ["| one |", "|---|"]


def test_levels_and_means_read_the_same_everywhere():
    assert level_label("eta", 0.5) == "η = 0.5" and level_label("eta", 2, short=True) == "2"
    assert level_label("bins", 5) == "5 bins" and level_label("bins", 5.0, short=True) == "5"
    assert mean_se(0.81234, 0.0049) == "0.812 ± 0.005"
