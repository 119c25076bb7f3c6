#!/usr/bin/env bash
# Run several gait-learning jobs one after another (each: benchmarks/gait_learning/run.sh EXP METHOD SEED [WORLD]):
#     nohup benchmarks/gait_learning/queue.sh "foot2d mfes 0" "foot2d mfes 1" > runs/gait_learning/queue-A.log 2>&1 &
cd "$(dirname "$0")/../.."
for job in "$@"; do
    echo "$(date -u +%H:%M:%S) start $job"
    # shellcheck disable=SC2086
    benchmarks/gait_learning/run.sh $job || echo "$(date -u +%H:%M:%S) FAILED $job"
    echo "$(date -u +%H:%M:%S) done $job"
done
