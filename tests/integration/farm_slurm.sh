#!/usr/bin/env bash
# farm_slurm.sh - clients/slurm/dapple-frame.sh on a one-node Slurm cluster
# that this script starts on loopback (Debian's slurm-wlm and munge, installed
# by `make test` as root): munged with its own key and socket, slurmctld -D and
# slurmd -D with a generated slurm.conf. The frame's tiles run as an array job
# that maps the scene file from a daemon's --cache-dir, a dependent job
# assembles them, and the frame is byte-identical to a single-node render.
. "$(dirname "$0")/lib.sh"
: "${DAPPLE:?set DAPPLE to the dapple client binary}"
FRAME="$(cd "$(dirname "$0")/../.." && pwd)/clients/slurm/dapple-frame.sh"
for tool in munged slurmctld slurmd sbatch; do
    if ! command -v "$tool" >/dev/null 2>&1; then
        skip "slurm_farm" "$tool is not installed (make test installs slurm-wlm and munge as root)"
        exit 0
    fi
done
if [ "$(id -u)" != 0 ]; then
    skip "slurm_farm" "a one-node Slurm cluster here runs its daemons as root"
    exit 0
fi

# The scene file comes from a daemon's cache directory, as on a farm.
CACHE="$T_TMP/cache"
start_server A --no-default-scene --workers 2 --cache-dir "$CACHE" || exit 1
post_json "$A_URL/v1/scenes?wait=1" "$SCENE_SMALL"
ID=$(jget id)
for i in $(seq 1 200); do [ -s "$CACHE/$ID.dapple" ] && break; sleep 0.05; done
check "scene_file_in_the_cache" [ -s "$CACHE/$ID.dapple" ]

S="$T_TMP/slurm"
mkdir -p "$S/state" "$S/spool"
head -c 1024 /dev/urandom >"$S/munge.key"
chmod 600 "$S/munge.key"
munged -F -f --socket="$S/munge.sock" --key-file="$S/munge.key" --pid-file="$S/munged.pid" \
    --log-file="$S/munged.log" --seed-file="$S/munged.seed" >"$S/munged.out" 2>&1 &
munged_pid=$!
T_PIDS+=("$munged_pid")
for i in $(seq 1 100); do [ -S "$S/munge.sock" ] && break; sleep 0.05; done
host=$(hostname -s)
export SLURM_CONF="$S/slurm.conf"
port_free() { ! (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
# sinfo waits for an unreachable controller (MessageTimeout): bounded here.
idle() { timeout 3 sinfo -h -o %t 2>/dev/null | grep -q idle; }
# A random port pair, checked free; a daemon that still dies at start (the
# port taken between the check and its bind) or a node not idle within 20 s
# gets another pair, up to five times.
up=0
for attempt in 1 2 3 4 5; do
    port=$((20000 + RANDOM % 40000))
    port_free "$port" && port_free $((port + 1)) || continue
    rm -rf "$S/state" "$S/spool" && mkdir -p "$S/state" "$S/spool"
    cat >"$S/slurm.conf" <<EOF
ClusterName=dapple
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$S/munge.sock
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$S/state
SlurmdSpoolDir=$S/spool
SlurmctldPidFile=$S/slurmctld.pid
SlurmdPidFile=$S/slurmd.pid
SlurmctldLogFile=$S/slurmctld.log
SlurmdLogFile=$S/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/builtin
SchedulerParameters=sched_interval=1,sched_min_interval=100000
MpiDefault=none
ReturnToService=2
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SwitchType=switch/none
NodeName=$host NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
PartitionName=farm Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
    slurmctld -D -i >"$S/slurmctld.out" 2>&1 &
    ctld=$!
    T_PIDS+=("$ctld")
    slurmd -D -N "$host" >"$S/slurmd.out" 2>&1 &
    slurmd_pid=$!
    T_PIDS+=("$slurmd_pid")
    deadline=$((SECONDS + 20))
    while [ "$SECONDS" -lt "$deadline" ] && kill -0 "$ctld" 2>/dev/null && kill -0 "$slurmd_pid" 2>/dev/null; do
        idle && { up=1; break; }
        sleep 0.2
    done
    [ "$up" = 1 ] && break
    echo "  slurm attempt $attempt on port $port did not come up" >&2
    kill -TERM "$slurmd_pid" "$ctld" 2>/dev/null
    wait "$slurmd_pid" "$ctld" 2>/dev/null
done
check "one_node_slurm_cluster_is_up" [ "$up" = 1 ] || { tail -n 20 "$S"/*.out "$S"/*.log >&2; exit 1; }

ARGS=(--seed 6 --spp 2 --rays 4 --effect ao)
jobs=$(DAPPLED="$DAPPLED" DAPPLE="$DAPPLE" SBATCH_FLAGS=--wait timeout 120 \
    "$FRAME" "$CACHE/$ID.dapple" "$T_TMP/frame.pfm" 100 70 32 "${ARGS[@]}" 2>"$T_TMP/frame.err")
check "frame_jobs_submitted_and_waited_for" [ -n "$jobs" ]
check "tiles_are_removed_once_assembled" [ ! -e "$T_TMP/frame.pfm.tiles" ]
"$DAPPLE" --server "$A_URL" --quiet render --scene "$ID" --width 100 --height 70 "${ARGS[@]}" -o "$T_TMP/single.pfm"
check "slurm_assembled_frame_is_byte_identical" cmp "$T_TMP/single.pfm" "$T_TMP/frame.pfm"
[ -s "$T_TMP/frame.pfm" ] || { cat "$T_TMP/frame.err" "$S"/*.log >&2; }

kill -TERM "$slurmd_pid" "$ctld" 2>/dev/null
wait "$slurmd_pid" "$ctld" 2>/dev/null
kill -TERM "$munged_pid" 2>/dev/null
wait "$munged_pid" 2>/dev/null
check "server_exits_cleanly" stop_server "$A_PID"
t_done
