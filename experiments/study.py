"""A comparison study: gather the results of a yade-batch table and write one report.

    /usr/bin/python3 experiments/study.py experiments/studies/friction.table --report reports/studies/friction
    /usr/bin/python3 experiments/study.py TABLE --report DIR --run [-j 1]     # yade-batch first, then the report
    /usr/bin/python3 experiments/study.py TABLE1 TABLE2 --report DIR          # one report, one curve per table
    experiments/run_study.sh friction restitution psd_width                   # the shipped studies

A study is a yade-batch table (``experiments/batch.py`` runs its rows; columns in
``yadelib/batchrun.py``) and the scene it varies.  Each row's result is OUT/<run id>/, found by
rebuilding the row's scene from the table.  The varied parameters are the columns that take
more than one value, or those of ``--x`` or of a ``# study-x: NAME[, NAME]`` line in the
table (``analysis/studies.py``; with several tables, those of the first).  Several tables make
one study with a series per table (e.g. one x reached in two ways): points are grouped by
table and x.  A table whose scene spreads a layer (a ``[recoater]``: yade-batch runs each row as
one pass) is measured by its layer (``analysis/spread_studies.py``: layer packing fraction,
coverage, Rq, mass per area, the accounting) instead of the bulk numbers of a poured bed.

Exit status: 0 every row finished; 3 a row failed, did not settle or has not run (each listed
with its error, and in the report); 2 the table cannot be read.  yade-batch's own exit status
says nothing about failed rows, so it is not used.
"""
import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from analysis import studies  # noqa: E402
from yadelib import batchrun  # noqa: E402
from yadelib.deposition import git_commit  # noqa: E402


def measures_of(records):
    """What the study measures: a spread layer's numbers when a row's scene has a [recoater]
    (``analysis.spread_studies``, over ``yadelib.spreading.layer_window``), else a poured bed's."""
    if any(rec.scene is not None and rec.scene.recoater is not None for rec in records):
        from analysis.spread_studies import spread_measures
        from yadelib.spreading import layer_window

        return spread_measures(layer_window)
    return studies.BED


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tables", nargs="+", metavar="table", help="the study's yade-batch table(s): one series each")
    ap.add_argument("--report", required=True, help="report folder (index.html, study.png, points.csv, rows.csv, study.json)")
    ap.add_argument("--out", default=None, help="results folder instead of the table's out column (results moved)")
    ap.add_argument("--x", action="append", default=None,
                    help=f"varied parameter: a scene field (dotted) or one of {', '.join(studies.DERIVED)}; repeatable")
    ap.add_argument("--run", action="store_true", help="run yade-batch over the table first (skips rows done)")
    ap.add_argument("-j", "--jobs", type=int, default=1, help="yade-batch jobs with --run (default 1: shared cores)")
    ap.add_argument("--logs", default=None, help="yade-batch log folder with --run (default results/studies/logs/TABLE)")
    ap.add_argument("--title", default=None)
    args = ap.parse_args(argv)
    try:
        for table in args.tables:
            batchrun.read_table(table)
    except batchrun.TableError as exc:
        print(f"study: {exc}", file=sys.stderr)
        return 2
    several = len(args.tables) > 1
    if args.run:
        for table in args.tables:
            logs = os.path.join(args.logs, os.path.splitext(os.path.basename(table))[0]) if args.logs and several else args.logs
            batchrun.run_batch(table, args.jobs, logs, root=ROOT)
    collected = [batchrun.collect(table, out=args.out, root=ROOT) for table in args.tables]
    records, table_xs = collected[0]
    xs = list(args.x or table_xs or batchrun.varied_columns([r.row for r in records]))
    measures = measures_of([rec for recs, _ in collected for rec in recs])
    rows = [row for table, (recs, _) in zip(args.tables, collected)
            for row in studies.study_rows(recs, xs, series=os.path.splitext(os.path.basename(table))[0] if several else "",
                                          measures=measures)]
    points = studies.summarise(rows, measures.tabulated)
    command = "/usr/bin/python3 experiments/study.py " + " ".join(argv if argv is not None else sys.argv[1:])
    path = studies.write_report(args.report, args.tables if several else args.tables[0], rows, points, xs, title=args.title, command=command,
                                commit=git_commit(), measures=measures)
    studies.print_summary(rows, points, xs, plotted=measures.plotted)
    print(f"report: {path}")
    return 3 if studies.not_finished(rows) else 0


if __name__ == "__main__":
    sys.exit(main())
