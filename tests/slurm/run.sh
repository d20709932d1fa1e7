#!/usr/bin/env bash
# End-to-end test of afc campaigns on a real Slurm: a throwaway one-node cluster on this
# machine runs a small campaign as an array job (docs/slurm/submit.sh), the shards are
# merged, and the merged folder must equal the same campaign run without Slurm, file for
# file. Then a campaign of longer runs has one array task stopped by SIGTERM in the middle
# (`scancel --batch --signal=TERM`): its merge must be refused, the task is requeued
# (`scontrol requeue`), it must resume (its log says so), and the merged folder must again
# equal the campaign run without Slurm.
#
#   bash tests/slurm/run.sh            # from the repository, after `cargo build --release`
#
# What it does, and why:
# * installs slurmctld, slurmd, slurm-client and munge with apt-get when they are missing
#   (Debian's packages; root, no systemd). A failed install fails the test: CI must not skip.
# * starts munged (as the munge user: it refuses to run as root), slurmctld and slurmd on
#   127.0.0.1 with a generated slurm.conf in a temporary folder. `SlurmctldHost=localhost`
#   works whatever the hostname is; slurmd gets its node name with -N.
# * every wait has a wall-clock deadline, and every sinfo/squeue call a `timeout`, because a
#   client retries for a long time when slurmctld is not there.
# * on any exit it cancels its jobs and stops the daemons it started (TERM, then KILL after a
#   bounded wait), by the PIDs it recorded; a munged that was already running is left alone.
#
# Settings: AFC_SLURM_TIMEOUT (seconds per wait, default 90), AFC_SLURM_PORT (default 6817),
# AFC_SLURM_KEEP=1 keeps the temporary folder.
set -euo pipefail

root=$(cd "$(dirname "$0")/../.." && pwd)
afc=$root/target/release/afc
timeout_s=${AFC_SLURM_TIMEOUT:-90}
port=${AFC_SLURM_PORT:-6817}
node=afc-node
t_start=$(date +%s.%N)

say() { echo "[slurm-test] $*" >&2; }
elapsed() { awk -v a="$t_start" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }'; }
# a process that exists and is not a zombie
running() { [ -r "/proc/$1/stat" ] && [ "$(awk '{ print $3 }' "/proc/$1/stat" 2>/dev/null)" != Z ]; }

[ -x "$afc" ] || { say "no release binary at $afc (run: cargo build --release)"; exit 1; }
[ "$(id -u)" = 0 ] || { say "must run as root (installs packages, starts daemons)"; exit 1; }

# --- install ---------------------------------------------------------------------------
missing=""
for c in slurmctld slurmd sbatch squeue sinfo munged; do
  command -v "$c" >/dev/null || missing=1
done
if [ -n "$missing" ]; then
  say "installing slurmctld slurmd slurm-client munge"
  added_policy=""
  if [ ! -e /usr/sbin/policy-rc.d ]; then
    # keep the packages' postinst from trying to start the daemons through init scripts
    printf '#!/bin/sh\nexit 101\n' > /usr/sbin/policy-rc.d
    chmod 755 /usr/sbin/policy-rc.d
    added_policy=1
  fi
  ok=1
  apt-get update -qq || ok=""
  if [ -n "$ok" ]; then
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      slurmctld slurmd slurm-client munge >/dev/null || ok=""
  fi
  [ -n "$added_policy" ] && rm -f /usr/sbin/policy-rc.d
  if [ -z "$ok" ]; then
    say "FAILED: could not install the Slurm packages (is the package mirror reachable?)"
    exit 1
  fi
  say "installed $(slurmd -V) after $(elapsed) s"
fi

# --- cluster ---------------------------------------------------------------------------
dir=$(mktemp -d /tmp/afc-slurm.XXXXXX)
mkdir -p "$dir/etc" "$dir/state" "$dir/spool" "$dir/log" "$dir/run"
conf=$dir/etc/slurm.conf
export SLURM_CONF=$conf
started_pids=()

dump_logs() {
  local f
  for f in "$dir"/log/*; do
    [ -f "$f" ] && { echo "--- $f"; tail -n 30 "$f"; } >&2
  done
  return 0
}

stop_pid() {   # TERM, wait up to 15 s, then KILL
  local pid=$1 i
  running "$pid" || return 0
  kill -TERM "$pid" 2>/dev/null || true
  for i in $(seq 1 75); do
    running "$pid" || return 0
    sleep 0.2
  done
  say "pid $pid ignored TERM; KILL"
  kill -KILL "$pid" 2>/dev/null || true
}

cleanup() {
  local status=$?
  set +e
  if [ ${#started_pids[@]} -gt 0 ]; then
    timeout 10 scancel --user=root >/dev/null 2>&1
    # stop in reverse order of start: slurmd, slurmctld, munged
    local i
    for ((i = ${#started_pids[@]} - 1; i >= 0; i--)); do
      stop_pid "${started_pids[$i]}"
    done
  fi
  [ "$status" != 0 ] && dump_logs
  if [ "${AFC_SLURM_KEEP:-}" = 1 ] || [ "$status" != 0 ]; then
    say "files kept in $dir"
  else
    rm -rf "$dir"
  fi
  say "$( [ "$status" = 0 ] && echo passed || echo FAILED ) after $(elapsed) s"
  exit "$status"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

fail() { say "FAILED: $*"; exit 1; }

port_in_use() { (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
for p in "$port" $((port + 1)); do
  port_in_use "$p" && fail "port $p is in use (another Slurm?); set AFC_SLURM_PORT"
done

mem=$(slurmd -C 2>/dev/null | sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p' | head -n 1)
cat > "$conf" <<CONF
# written by tests/slurm/run.sh for one test run
ClusterName=afc-test
SlurmctldHost=localhost
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MailProg=/bin/true
MpiDefault=none
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/run/slurmctld.pid
SlurmdPidFile=$dir/run/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
SchedulerParameters=batch_sched_delay=0,sched_min_interval=0
MinJobAge=3600
ReturnToService=2
SlurmdParameters=config_overrides
NodeName=$node NodeAddr=127.0.0.1 CPUs=4 RealMemory=${mem:-1000} State=UNKNOWN
PartitionName=test Nodes=$node Default=YES MaxTime=INFINITE State=UP
CONF

munge_ok() { munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1; }
if munge_ok; then
  say "using the munged that is already running (it is not stopped afterwards)"
else
  mkdir -p /run/munge
  chown munge:munge /run/munge
  if [ ! -s /etc/munge/munge.key ]; then
    mungekey --create --keyfile=/etc/munge/munge.key
    chown munge:munge /etc/munge/munge.key
    chmod 0600 /etc/munge/munge.key
  fi
  rm -f /run/munge/munged.pid
  # setpriv execs munged, so $! is munged itself
  setpriv --reuid=munge --regid=munge --init-groups /usr/sbin/munged -F \
    >"$dir/log/munged.out" 2>&1 </dev/null &
  started_pids+=($!)
  deadline=$(($(date +%s) + timeout_s))
  until munge_ok; do
    running "${started_pids[0]}" || fail "munged exited"
    [ "$(date +%s)" -lt "$deadline" ] || fail "munged does not answer after ${timeout_s}s"
    sleep 0.2
  done
fi

/usr/sbin/slurmctld -D -i -f "$conf" >"$dir/log/slurmctld.out" 2>&1 </dev/null &
ctld=$!
started_pids+=("$ctld")
/usr/sbin/slurmd -D -N "$node" -f "$conf" >"$dir/log/slurmd.out" 2>&1 </dev/null &
slurmd_pid=$!
started_pids+=("$slurmd_pid")
deadline=$(($(date +%s) + timeout_s))
while :; do
  running "$ctld" || fail "slurmctld exited during start-up"
  running "$slurmd_pid" || fail "slurmd exited during start-up"
  state=$(timeout 5 sinfo -h -N -n "$node" -o %t 2>/dev/null || true)
  [ "$state" = idle ] && break
  [ "$(date +%s)" -lt "$deadline" ] || fail "node not idle after ${timeout_s}s (state '${state:-no answer}')"
  sleep 0.3
done
say "cluster up after $(elapsed) s"

# --- the campaign ------------------------------------------------------------------------
scenario=$dir/campaign.toml
sed -e 's/^duration = 200.0$/duration = 3.0/' \
    -e 's/^start = 50.0$/start = 1.0/' -e 's/^end = 100.0$/end = 2.0/' \
    -e 's/^start = 150.0$/start = 2.5/' \
    "$root/scenarios/ch6_lock_in_place_limited.toml" > "$scenario"
grep -q '^duration = 3.0$' "$scenario" || fail "could not shorten the scenario"
cat >> "$scenario" <<'TOML'

[sweep]
events = [1, 2]
start = [0.5, 1.5]
length = [0.5, 1.0]
gap = [0.2, 0.5]
value = [-40.0, 40.0]
limit_scale = [0.9, 1.3]

[sweep.parameters]
m_p = [8.0, 12.0]
TOML
samples=10
seed=5
"$afc" sweep "$scenario" --samples $samples --seed $seed --out "$dir/whole" --quiet >/dev/null

read -r array merge < <(AFC=$afc "$root/docs/slurm/submit.sh" "$scenario" "$dir/cluster" $samples 2 $seed)
say "submitted array job $array (2 tasks) and merge job $merge"
deadline=$(($(date +%s) + timeout_s))
while :; do
  if queued=$(timeout 5 squeue -h --jobs="$array,$merge" -o %i 2>/dev/null) && [ -z "$queued" ]; then
    break
  fi
  running "$ctld" || fail "slurmctld exited while the jobs ran"
  [ "$(date +%s)" -lt "$deadline" ] || { timeout 5 squeue >&2 || true; fail "jobs not finished after ${timeout_s}s"; }
  sleep 0.3
done
states=$(timeout 5 squeue -h -t all --jobs="$array,$merge" -o '%i %T' | sort)
echo "$states"
[ "$(echo "$states" | wc -l)" = 3 ] || fail "expected 2 array tasks and the merge job, got: $states"
if echo "$states" | grep -qv COMPLETED; then
  for f in "$dir"/cluster/slurm-*.out; do { echo "--- $f"; cat "$f"; } >&2; done
  fail "a job did not complete"
fi
say "jobs done after $(elapsed) s"

# --- merged == unsharded -----------------------------------------------------------------
for shard in 0 1; do
  [ -s "$dir/cluster/shard-$shard-of-2/runs.csv" ] || fail "shard $shard wrote no runs.csv"
done
cmp "$dir/whole/runs.csv" "$dir/cluster/merged/runs.csv" || fail "merged runs.csv differs from the unsharded run"
(cd "$dir/whole" && find . -type f | sort) > "$dir/whole.files"
(cd "$dir/cluster/merged" && find . -type f | sort) > "$dir/merged.files"
cmp "$dir/whole.files" "$dir/merged.files" || fail "the merged folder has other files than the unsharded one"
while read -r f; do
  cmp "$dir/whole/$f" "$dir/cluster/merged/$f" || fail "$f differs"
done < "$dir/whole.files"
rows=$(($(wc -l < "$dir/whole/runs.csv") - 1))
[ "$rows" = $((2 * samples)) ] || fail "expected $((2 * samples)) rows, got $rows"
echo "slurm campaign: $rows runs in 2 array tasks, merged folder equals the unsharded run ($(wc -l < "$dir/whole.files") files)"

# --- a task stopped by SIGTERM: merge refused, requeued, resumed ----------------------------
# the same campaign with runs of 40 s of simulated time, so that a task is stopped mid-way
long=$dir/long.toml
sed -e 's/^duration = 3.0$/duration = 40.0/' "$scenario" > "$long"
grep -q '^duration = 40.0$' "$long" || fail "could not lengthen the scenario"
"$afc" sweep "$long" --samples $samples --seed $seed --out "$dir/long-whole" --quiet >/dev/null
stop=$dir/stop
mkdir -p "$stop"
array2=$(AFC=$afc sbatch --parsable --array=0-1 --output="$stop/slurm-%A_%a.out" \
  "$root/docs/slurm/campaign.sbatch" "$long" "$stop" $samples $seed)
array2=${array2%%;*}
say "submitted array job $array2 (2 tasks of longer runs)"

# the state of one array task (empty while slurmctld does not answer)
task_state() { timeout 5 squeue -h -t all --jobs="$1" -o %T 2>/dev/null | head -n 1 || true; }
# waits until task $1 is in one of the states $2 (a regex)
wait_state() {
  local deadline=$(($(date +%s) + timeout_s)) state
  while :; do
    state=$(task_state "$1")
    echo "$state" | grep -Eqx "$2" && return 0
    running "$ctld" || fail "slurmctld exited while $1 ran"
    if [ "$(date +%s)" -ge "$deadline" ]; then
      timeout 5 scontrol show job "$1" >&2 || true
      fail "task $1 is '${state:-unknown}', not $2, after ${timeout_s}s"
    fi
    sleep 0.2
  done
}

journal=$stop/shard-1-of-2/journal.jsonl
deadline=$(($(date +%s) + timeout_s))
until [ -s "$journal" ]; do
  [ "$(date +%s)" -lt "$deadline" ] || fail "task 1 completed no run in ${timeout_s}s"
  sleep 0.1
done
timeout 10 scancel --batch --signal=TERM "${array2}_1" || fail "scancel --signal=TERM failed"
wait_state "${array2}_1" 'FAILED|COMPLETED'
[ "$(task_state "${array2}_1")" = FAILED ] || fail "task 1 ran to its end before the signal stopped it (make the runs longer)"
grep -q '"status": "interrupted"' "$stop/shard-1-of-2/summary.json" || fail "task 1's summary.json does not say interrupted"
say "task 1 stopped after $(wc -l < "$journal") completed runs"
wait_state "${array2}_0" COMPLETED

if "$afc" sweep-merge "$stop" --out "$stop/merged" >/dev/null 2>"$dir/refused.err"; then
  fail "sweep-merge took the interrupted shard"
fi
grep -q "shard-1-of-2: incomplete shard" "$dir/refused.err" || fail "the refusal does not name the shard: $(cat "$dir/refused.err")"
[ ! -e "$stop/merged" ] || fail "the refused merge wrote $stop/merged"
say "merge refused: $(cat "$dir/refused.err")"

# slurmd revokes a killed job's credential with a time in whole seconds, and rejects a launch
# whose credential is not newer ("Job credential revoked"): a task requeued within the second
# of its kill fails to start. Wait past that second, and requeue again should a launch still
# be rejected.
for attempt in 1 2 3; do
  sleep 2
  timeout 10 scontrol requeue "${array2}_1" || fail "scontrol requeue failed"
  # Slurm holds a requeued job back for about two minutes (its BeginTime); start it at once
  timeout 10 scontrol update JobId="${array2}_1" StartTime=now || fail "cannot release the requeued task"
  wait_state "${array2}_1" 'FAILED|COMPLETED'
  [ "$(task_state "${array2}_1")" = COMPLETED ] && break
  grep -q "^resuming " "$stop/slurm-${array2}_1.out" && fail "the resumed task failed: $(tail -n 5 "$stop/slurm-${array2}_1.out")"
  say "the requeued task was not launched (attempt $attempt); requeueing again"
done
[ "$(task_state "${array2}_1")" = COMPLETED ] || fail "the requeued task never completed"
grep -q "^resuming .*completed runs kept" "$stop/slurm-${array2}_1.out" || {
  cat "$stop/slurm-${array2}_1.out" >&2
  fail "the requeued task did not resume"
}
[ ! -e "$journal" ] || fail "the resumed shard kept its journal"
"$afc" sweep-merge "$stop" --out "$stop/merged" >/dev/null || fail "sweep-merge of the resumed shards failed"
(cd "$dir/long-whole" && find . -type f | sort) > "$dir/long-whole.files"
(cd "$stop/merged" && find . -type f | sort) > "$dir/long-merged.files"
cmp "$dir/long-whole.files" "$dir/long-merged.files" || fail "the resumed merge has other files than the unsharded run"
while read -r f; do
  cmp "$dir/long-whole/$f" "$stop/merged/$f" || fail "$f differs after the resume"
done < "$dir/long-whole.files"
echo "slurm resume: task 1 stopped by SIGTERM, merge refused, requeued and resumed; merged folder equals the unsharded run"
