#!/bin/bash
# The default leaderboard, 1 and 2 workers, at the session's start (b0ae5bf) and now, back to back.
cd /work/main && . .venv/bin/activate
for rep in 1; do
for code in before after; do
  for w in 1 2; do
    rm -rf /tmp/ba-$code-$w
    if [ $code = before ]; then export PYTHONPATH=/tmp/oldpkg; else unset PYTHONPATH; fi
    s=$(date +%s.%N)
    python -m acord_bench.cli run --out /tmp/ba-$code-$w --no-report --workers $w > /dev/null 2>&1
    e=$(date +%s.%N)
    echo "$code workers=$w $(echo "$e - $s" | bc) s"
  done
done
done
unset PYTHONPATH
cmp /tmp/ba-before-1/results.csv /tmp/ba-after-1/results.csv && echo "results.csv identical before/after"
