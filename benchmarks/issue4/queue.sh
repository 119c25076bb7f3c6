#!/usr/bin/env bash
# Run several issue-4 jobs one after another (each: benchmarks/issue4/run.sh EXP METHOD SEED [WORLD]):
#     nohup benchmarks/issue4/queue.sh "foot2d mfes 0" "foot2d mfes 1" > runs/issue4/queue-A.log 2>&1 &
cd "$(dirname "$0")/../.."
for job in "$@"; do
    echo "$(date -u +%H:%M:%S) start $job"
    # shellcheck disable=SC2086
    benchmarks/issue4/run.sh $job || echo "$(date -u +%H:%M:%S) FAILED $job"
    echo "$(date -u +%H:%M:%S) done $job"
done
