#!/usr/bin/env bash
# A real single-node Slurm cluster on localhost: a 4-way job-array build of a synthetic bundle
# and a dependent merge, compared byte for byte with a single-machine build. Installs Debian's
# Slurm and munge if missing; shuts the daemons down on exit.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
cd "$repo"

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends slurmctld slurmd slurm-client munge >/dev/null
fi

cargo build -q -p cofls
export COFLS="$repo/target/debug/cofls"

B=$(mktemp -d /tmp/cofls-slurm.XXXXXX)
mkdir -p "$B"/munge "$B"/slurm/{state,spool,run,log} "$B"/work
export SLURM_CONF="$B/slurm/slurm.conf"
cat > "$SLURM_CONF" <<CONF
ClusterName=cofls-ci
SlurmctldHost=localhost
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$B/munge/munge.socket.2
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
DependencyParameters=kill_invalid_depend
StateSaveLocation=$B/slurm/state
SlurmdSpoolDir=$B/slurm/spool
SlurmctldPidFile=$B/slurm/run/slurmctld.pid
SlurmdPidFile=$B/slurm/run/slurmd.pid
SlurmctldLogFile=$B/slurm/log/slurmctld.log
SlurmdLogFile=$B/slurm/log/slurmd.log
SlurmctldPort=6817
SlurmdPort=6818
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=4000 State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF

shutdown() {
    scontrol shutdown >/dev/null 2>&1 || true
    for _ in $(seq 1 20); do
        pgrep -f "slurm(ctl)?d -f $SLURM_CONF" >/dev/null || break
        sleep 0.25
    done
    pkill -f "slurmctld -f $SLURM_CONF" 2>/dev/null || true
    pkill -f "slurmd -f $SLURM_CONF" 2>/dev/null || true
    [ -f "$B/munge/munged.pid" ] && kill "$(cat "$B/munge/munged.pid")" 2>/dev/null || true
    rm -rf "$B"
}
trap shutdown EXIT

mungekey --create --keyfile="$B/munge/munge.key" >/dev/null 2>&1 || dd if=/dev/urandom of="$B/munge/munge.key" bs=1024 count=1 2>/dev/null
chmod 600 "$B/munge/munge.key"
munged --key-file="$B/munge/munge.key" --socket="$B/munge/munge.socket.2" --pid-file="$B/munge/munged.pid" \
       --log-file="$B/munge/munged.log" --seed-file="$B/munge/munged.seed" --force
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"
for _ in $(seq 1 150); do
    [ "$(sinfo -h -N -o %t 2>/dev/null)" = idle ] && break
    sleep 0.2
done
[ "$(sinfo -h -N -o %t)" = idle ] || { echo "slurm node did not come up"; cat "$B"/slurm/log/*.log; exit 1; }

"$COFLS" -q synth --out "$B/work/bundle" --scenes 2 --episodes 8 --seed 3 >/dev/null
printf '[pipeline]\nepisodes_per_shard = 1\n' > "$B/work/config.toml"
"$COFLS" -q build --bundle "$B/work/bundle" --out "$B/work/single" --config "$B/work/config.toml" >/dev/null

cd "$B/work"
read -r array merge < <("$repo/tools/slurm/submit.sh" 4 "$B/work/bundle" "$B/work/cluster" "$B/work/config.toml")
echo "slurm: array job $array, merge job $merge"
for _ in $(seq 1 600); do
    [ -z "$(squeue -h 2>/dev/null)" ] && break
    sleep 0.5
done
state=$(scontrol show job "$merge" | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p')
if [ "$state" != COMPLETED ]; then
    echo "the merge job ended in state '$state'"
    tail -n 50 "$B"/work/*.log || true
    exit 1
fi
tasks=$(ls "$B"/work/cluster/parts/part-*-of-4.json | wc -l)
[ "$tasks" = 4 ] || { echo "expected 4 part manifests, found $tasks"; exit 1; }
diff -r --exclude=.cofls --exclude=parts "$B/work/single" "$B/work/cluster"
"$COFLS" verify --out "$B/work/cluster" >/dev/null
echo "slurm: 4-way array build + merge is byte-identical to the single-machine build"
