#!/bin/sh
# Run comparison studies end to end (issue 9): yade-batch over each study's table, then the
# aggregation into reports/studies/NAME/.  Rows already done are skipped (the run id is the
# scene identity), an interrupted row resumes from its checkpoint, a failed row is reported.
#
#   experiments/run_study.sh [-j N] NAME [NAME ...]      NAME: friction, restitution, psd_width, stiffness
#
# -j: parallel yade-batch jobs (default 1: the cores are shared; use -j2 on an idle machine).
# Beds go to results/studies/runs/ (shared by all studies: a point common to two studies is
# computed once), yade-batch logs to results/studies/logs/NAME/.
# Do not edit a table while yade-batch runs it: each job reads its row by line number when it
# starts (YADE_BATCH=table:LINE), so an inserted or deleted line shifts the rows of later jobs.
set -e
cd "$(dirname "$0")/.."
JOBS=1
if [ "$1" = "-j" ]; then JOBS=$2; shift 2; fi
[ $# -gt 0 ] || { echo "usage: $0 [-j N] NAME [NAME ...]" >&2; exit 2; }
export OMP_NUM_THREADS=1
for NAME in "$@"; do
    TABLE=experiments/studies/$NAME.table
    [ -f "$TABLE" ] || { echo "no study table $TABLE" >&2; exit 2; }
    mkdir -p "results/studies/logs/$NAME"
    # yade-batch exits non-zero when a row failed; the aggregation reports failed rows
    yade-batch -j"$JOBS" --job-threads 1 --log "results/studies/logs/$NAME/@.log" "$TABLE" experiments/batch.py || true
    /usr/bin/python3 experiments/study.py "$TABLE" --report "reports/studies/$NAME"
done
