#!/bin/bash
# A shot as a Slurm job array: task N renders frames N .. N+RENDERNODE_CHUNK-1 through the
# rendernode node on the host Slurm gave it (RENDERNODE_NODE, default localhost:50651; the
# token and TLS variables pass through as for the CLI).
#
#   sbatch --array=1-240:4 --export=ALL,RENDERNODE_CHUNK=4,RENDERNODE_LAST_FRAME=240 \
#          rendernode-array.sbatch \
#          /show/shot010/scene.json --spp 256 --out /show/shot010/render
#
# Exit codes: 0 done; 1 the job failed on the node; 2 the node refused the job (fix the job);
# 75 the node is drained, shutting down or unreachable: with RequeueExit=75 in slurm.conf Slurm
# puts the task back in the queue instead of failing it.
#SBATCH --job-name=rendernode
#SBATCH --cpus-per-task=2
#SBATCH --output=rendernode-%A_%a.log
set -uo pipefail
if [ $# -lt 1 ] || [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
  echo "usage: sbatch --array=FIRST-LAST[:STEP] rendernode-array.sbatch SCENE [render options]" >&2
  exit 2
fi
scene=$1
shift
chunk=${RENDERNODE_CHUNK:-1}
first=$SLURM_ARRAY_TASK_ID
last=$((first + chunk - 1))
if [ -n "${RENDERNODE_LAST_FRAME:-}" ] && [ "$last" -gt "$RENDERNODE_LAST_FRAME" ]; then
  last=$RENDERNODE_LAST_FRAME  # the shot's end, when it is not a whole number of chunks
fi
echo "rendernode: task $SLURM_ARRAY_TASK_ID of job ${SLURM_ARRAY_JOB_ID:-?}: frames $first-$last of $scene on $(hostname)"
"${RENDERNODE_CLI:-rendernode}" --node "${RENDERNODE_NODE:-localhost:50651}" \
  render "$scene" --frames "$first-$last" "$@"
code=$?
case $code in
  0|1|2) exit $code ;;
  3) echo "rendernode: the node does not take work now; giving the task back (exit 75)"; exit 75 ;;
  *) exit 1 ;;
esac
