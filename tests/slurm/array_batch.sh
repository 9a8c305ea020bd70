#!/usr/bin/env bash
# `batch` on a real Slurm: starts a single-node cluster (slurmctld, slurmd,
# munge; run as root, or with sudo), registers simulated scans as a 4-task
# job array, merges the shards, and checks that every registered mesh and
# the merged manifest equal an unsharded run's, byte for byte.
#
#   tests/slurm/array_batch.sh MORPHFACE_BINARY ICT_MODEL.npz WORKDIR
#
# Exit 77 when the cluster itself does not start (the daemons' logs are
# printed): a machine without what Slurm needs, not a morphface failure.
set -euo pipefail
mf=$(realpath "$1"); ict=$(realpath "$2"); w=$3
as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }
rm -rf "$w"; mkdir -p "$w"/{state,spool,logs}; w=$(realpath "$w")
host=$(hostname -s)
conf=$w/slurm.conf
cat > "$conf" <<CONF
ClusterName=morphface-test
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$w/state
SlurmdSpoolDir=$w/spool
SlurmctldPidFile=$w/slurmctld.pid
SlurmdPidFile=$w/slurmd.pid
SlurmctldLogFile=$w/slurmctld.log
SlurmdLogFile=$w/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
NodeName=$host CPUs=$(nproc) State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=60 State=UP
CONF
export SLURM_CONF=$conf
stop() {
  as_root env SLURM_CONF="$conf" scontrol shutdown >/dev/null 2>&1 || true
  sleep 1
  for p in "$w/slurmd.pid" "$w/slurmctld.pid"; do [ -f "$p" ] && as_root kill "$(cat "$p")" 2>/dev/null || true; done
}
trap stop EXIT
if ! pgrep -x munged >/dev/null; then
  [ -s /etc/munge/munge.key ] || as_root mungekey --create --force 2>/dev/null || as_root /usr/sbin/create-munge-key -f
  as_root mkdir -p /run/munge && as_root chown munge: /run/munge /etc/munge/munge.key 2>/dev/null || true
  as_root /usr/sbin/munged --force 2>/dev/null || as_root runuser -u munge -- /usr/sbin/munged
fi
as_root env SLURM_CONF="$conf" slurmctld || { cat "$w"/slurmctld.log >&2 2>/dev/null; exit 77; }
as_root env SLURM_CONF="$conf" slurmd || { cat "$w"/slurmd.log >&2 2>/dev/null; exit 77; }
for _ in $(seq 60); do
  sinfo -h -o %T 2>/dev/null | grep -qE '^idle' && break
  sleep 1
done
sinfo -h -o %T 2>/dev/null | grep -qE '^idle' || { echo "slurm: the node never became idle" >&2; cat "$w"/slurm*.log >&2; exit 77; }

# Seven simulated scans, one without landmarks (detected).
csv="scan,landmarks,identity,expression"
i=0
for e in neutral happy surprise sad anger disgust fear; do
  i=$((i + 1))
  "$mf" synth --model "$ict" --out "$w/scans/s$i" --seed "$i" --expression "$e" --resolution-mm 1.2 >>"$w/logs/synth.log" 2>&1
  lm="scans/s$i/landmarks.txt"; [ "$e" = fear ] && lm=""
  csv+=$'\n'"scans/s$i/scan.ply,$lm,person$((i % 3)),$e"
done
echo "$csv" > "$w/scans.csv"

echo "-- sbatch --array=1-4 (4 shards of 7 scans)"
t0=$(date +%s)
as_root env SLURM_CONF="$conf" sbatch --wait --array=1-4 --output="$w/logs/task-%a.out" --chdir="$w" \
  --wrap "$mf batch --manifest $w/scans.csv --out $w/sharded --jobs 1 --no-progress"
echo "array done in $(( $(date +%s) - t0 )) s"
for a in 1 2 3 4; do
  grep -q "in this shard" "$w/logs/task-$a.out" || { cat "$w/logs/task-$a.out" >&2; exit 1; }
  sed -n 's/^batch: .*, \([0-9]*\) in this shard.*/task '"$a"': \1 scans/p' "$w/logs/task-$a.out"
done
shards=$(ls "$w"/sharded/registered.shard-*-of-4.csv | wc -l)
[ "$shards" -eq 4 ] || { echo "expected 4 shard manifests, found $shards" >&2; exit 1; }
echo "-- merge (the same command, no array) and an unsharded run"
"$mf" batch --manifest "$w/scans.csv" --out "$w/sharded" --no-progress 2>&1 | grep "already done"
"$mf" batch --manifest "$w/scans.csv" --out "$w/whole" --jobs 1 --no-progress 2>/dev/null >/dev/null
cmp "$w/whole/registered.csv" "$w/sharded/registered.csv"
n=0
for f in "$w"/whole/registered/*.ply; do
  cmp "$f" "$w/sharded/registered/$(basename "$f")"
  n=$((n + 1))
done
[ "$n" -eq 7 ] || { echo "expected 7 registered meshes, found $n" >&2; exit 1; }
echo "slurm array batch: $n meshes and the merged manifest equal the unsharded run's"
