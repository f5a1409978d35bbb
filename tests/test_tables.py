"""The summary's Markdown and LaTeX texts (reports.tables writes them itself): expected
texts written out by hand, and pandas' own writers (to_markdown through tabulate, to_latex
through its Styler) as a second computation of the same layouts."""
import numpy as np
import pandas as pd
import pytest

from reports.results import split_identities
from reports.tables import (formatted, latex_escape, markdown_table, summary_latex,
                            summary_table, write_summary)
from reports.testing import fixed_results

# summary_table(fixed_results()) (its numbers worked out in tests/test_reports.py) as one
# booktabs tabular: text columns left, numbers right, `_` escaped, an empty mirror_ok.
GOLDEN_LATEX = r"""\begin{tabular}{lllrrrrrrrrrrrr}
\toprule
dataset & method & metric & trials & ok & failed & skipped & mean & median & p90 & ci95\_low & ci95\_high & mirror\_ok & iterations & seconds \\
\midrule
christy[D=3] & para & shape\_rms\_mirror & 5 & 3 & 1 & 1 & inf & 0.25 & inf & 0.15 & inf & 0.6667 & 4 & 0.002 \\
christy[D=3] & affine\_iterative & shape\_rms\_mirror & 5 & 5 & 0 & 0 & 0.07 & 0.07 & 0.086 & 0.058 & 0.082 & 1 & 7 & 0.01 \\
dino & para & fit\_px & 2 & 2 & 0 & 0 & 2 & 2 & 2.4 & 1.5 & 2.5 &  & 1 & 0.5 \\
\bottomrule
\end{tabular}
"""


def test_summary_latex_golden():
    assert summary_latex(summary_table(fixed_results())) == GOLDEN_LATEX


def test_labels_with_special_characters(tmp_path):
    rows = fixed_results().replace({"method": {"para": "para_50%"},
                                    "dataset": {"dino": "dino & co"}})
    paths = write_summary(rows, tmp_path)
    tex = paths["tex"].read_text().splitlines()
    assert tex[4] == (r"christy[D=3] & para\_50\% & shape\_rms\_mirror & 5 & 3 & 1 & 1 & inf "
                      r"& 0.25 & inf & 0.15 & inf & 0.6667 & 4 & 0.002 \\")
    assert tex[6] == (r"dino \& co & para\_50\% & fit\_px & 2 & 2 & 0 & 0 & 2 & 2 & 2.4 & 1.5 "
                      r"& 2.5 &  & 1 & 0.5 \\")
    md = paths["md"].read_text()
    assert "## dino & co\n" in md
    assert """\
| method   |   trials |   ok |   failed |   skipped |   mean |   median |   p90 |   ci95_low |   ci95_high |   mirror_ok |   iterations |   seconds |
|:---------|---------:|-----:|---------:|----------:|-------:|---------:|------:|-----------:|------------:|------------:|-------------:|----------:|
| para_50% |        2 |    2 |        0 |         0 |      2 |        2 |   2.4 |        1.5 |         2.5 |             |            1 |       0.5 |
""" in md


@pytest.mark.parametrize("text, escaped", [
    ("a_b", r"a\_b"), ("50%", r"50\%"), ("x & y", r"x \& y"), ("$#{}", r"\$\#\{\}"),
    ("~x", r"\textasciitilde x"), ("2^3", r"2\textasciicircum 3"),
    ("a\\b", r"a\textbackslash b"),
    # a control word swallows the space after it: \space keeps it
    ("~ x", r"\textasciitilde \space x"), ("a\\ b", r"a\textbackslash \space b"),
    ("^^ ", r"\textasciicircum \textasciicircum \space "),
])
def test_latex_escaping(text, escaped):
    assert latex_escape(text) == escaped


TABLES = {
    "numbers and text": pd.DataFrame({"method": ["a_b", "x & y", " padded "],
                                      "mean": [0.5, np.inf, np.nan], "ok": [1, 20, 300]}),
    "specials": pd.DataFrame({"50% ~ok^": ["$#{}", "back\\ slash", "|pipe|"]}),
    "no rows": pd.DataFrame({"method": pd.Series([], dtype=object),
                             "mean": pd.Series([], dtype=float)}),
    "wide characters": pd.DataFrame({"method": ["日本", "µ"], "mean": [1.0, 2.0]}),
}


@pytest.mark.parametrize("name", TABLES)
def test_the_texts_are_pandas_own(name):
    table = TABLES[name]
    text = formatted(table)
    numeric = [pd.api.types.is_numeric_dtype(table[c]) for c in table]
    assert markdown_table(table) == text.to_markdown(
        index=False, disable_numparse=True, colalign=["right" if n else "left" for n in numeric])
    assert summary_latex(table) == text.to_latex(
        index=False, escape=True, column_format="".join("r" if n else "l" for n in numeric))


def test_only_mixed_labels_are_split():
    raw = pd.DataFrame({
        "dataset": ["d1"] * 4 + ["d2"] * 2 + ["d3"],
        "method": ["m"] * 4 + ["m"] * 2 + ["m"],
        "config_digest": ["aaaa1111xx", "aaaa1111xx", "bbbb2222xx", "bbbb2222xx",
                          "cccc3333xx", "cccc3333xx", "dddd4444xx"],
        "version": ["1"] * 7,
        "commit": ["c0ffee0000abc", "c0ffee0000abc", "c0ffee0000abc", "c0ffee0000abc",
                   "0123456789abc", "fedcba9876abc", "c0ffee0000abc"]})
    out = split_identities(raw)
    assert out["method"].tolist() == [
        "m (config aaaa1111)", "m (config aaaa1111)", "m (config bbbb2222)",
        "m (config bbbb2222)", "m (code 0123456789)", "m (code fedcba9876)", "m"]
    assert raw["method"].tolist() == ["m"] * 7  # the input is left as it was
    one = raw[raw["dataset"] != "d1"].assign(commit="c0ffee0000abc")
    assert split_identities(one) is one  # no label is mixed: nothing to tell apart
