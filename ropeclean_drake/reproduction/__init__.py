"""Chapter 5's simulation tables under the thesis's own model first, then under ours
(``ropeclean reproduce``; docs/reproduction.md is its output).

``readings``: the tables, the freedom the thesis's text leaves and the readings of it; ``cells``:
the runs, the one reading per table that fits best, the bounds and each cell's verdict;
``claims``: the claims of Sec. 5.2 and their verdicts; ``document``: the CSVs, the figure and the
page."""
