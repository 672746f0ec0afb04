"""Reproduce the paper's Section 4 over many noise seeds and judge every claim (``quadrotor-cosim
report``; system/report.py calls ``command.main``).

examples:
    quadrotor-cosim report --seeds 1 --stop-time 1 --serial --out my_report   # a smoke run
    quadrotor-cosim report --seeds 1             # a quick look: one seed, no intervals
    quadrotor-cosim report                       # 20 seeds, full length, into out/report/
With --tuning DIR (the --out of `quadrotor-cosim tune SPEC --compare`) the report has the
equal-budget tuning section.
In a source checkout, the committed report and README's verdict block:
    python -m quadrotor_cosim.system.report --out docs/report --update-readme

Every scenario of ``experiments.EXPERIMENTS`` runs once per seed 1..n on the ensemble driver
(system/quadrotor/statistics.py: a LocalCluster of 2 worker processes, or ``--scheduler``).
Compared sides use the same seeds, so each pair sees the same noise. Writes ``DIR/report.md``
(tables as mean ± 95 % half-width beside the paper's numbers, one verdict per claim under the
rule of ``statistics.VERDICT_RULE``), ``DIR/tables.json`` (with a ``statistics`` entry per
claim and the sensitivity grids), ``DIR/verdicts.md`` (the verdict table README includes between
its markers), one figure per claim (``fig_claim_<id>.png``) and the seed-1 figures; with
``--update-readme`` also the generated blocks of docs/filter.md and docs/controller.md. The
sensitivity grids (grids.py) run the free constants' cells on the first seeds. ``--tuning DIR`` adds the
equal-budget tuning comparison of system/tune.py as its own section
(system/tuning/report_section.py). Nothing here is hard-coded but the paper's own numbers
(system/quadrotor/paper.py). Exit status 2 on bad input.

The modules, by job:

| module | job |
|---|---|
| ``experiments`` | the experiments (scenario files per compared side), their labels, the metrics of the runs by seed |
| ``analysis`` | the Table 4 KF-bias analysis (our own, not the paper's) |
| ``claims`` | every claim of the paper as a paired comparison, its margin and its verdict |
| ``grids``, ``sensitivity``, ``sensitivity_text`` | the sensitivity grids: cells, numbers, text |
| ``docblocks`` | the generated blocks of docs/filter.md and docs/controller.md |
| ``tables`` | the tables (tables.json) and the markdown helpers |
| ``text``, ``text_tables`` | report.md, section by section |
| ``verdicts`` | verdicts.md and README's generated block |
| ``figures`` | the figures |
| ``command`` | the command line: options, checks, runs, writing |
"""
