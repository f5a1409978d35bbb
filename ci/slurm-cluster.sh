#!/usr/bin/env bash
# A single-node Slurm cluster with job accounting, for the tests of cluster sweeps.
#
#   ci/slurm-cluster.sh start [DIR]   start munged, mariadbd, slurmdbd, slurmctld, slurmd
#   ci/slurm-cluster.sh stop [DIR]    stop exactly the daemons that `start` started
#
# Everything (configs, state, spool, logs, pid files, the accounting database) lives under
# DIR (default: $SLURM_CLUSTER_DIR, else $TMPDIR/affine-bench-slurm); nothing goes through
# systemd or /etc. Commands reach the cluster with `export SLURM_CONF=DIR/slurm.conf`, which
# `start` prints. Two clusters on one machine need different ports (SLURM_CLUSTER_PORT).
# Needs root and Debian's slurm-wlm, munge, slurmdbd and mariadb-server.
# Accounting matters: without it submitit cannot see that a job died (it waits forever).
set -euo pipefail

cmd=${1:-}
dir=${2:-${SLURM_CLUSTER_DIR:-${TMPDIR:-/tmp}/affine-bench-slurm}}
# slurmctld, slurmd, slurmdbd and mariadbd listen on PORT .. PORT+3 (127.0.0.1 for mariadbd)
port=${SLURM_CLUSTER_PORT:-6817}
# started last, stopped first
daemons=(slurmd slurmctld slurmdbd mariadbd munged)

pid_file() { echo "$dir/run/$1.pid"; }

wait_for() {  # wait_for SECONDS WHAT COMMAND...: until COMMAND succeeds
    local seconds=$1 what=$2
    shift 2
    local end=$((SECONDS + seconds))
    while ((SECONDS < end)); do
        if timeout 5 "$@" >/dev/null 2>&1; then return 0; fi
        sleep 0.2
    done
    echo "slurm-cluster: $what did not come up within $seconds s; logs in $dir/log" >&2
    return 1
}

write_configs() {
    local host cpus
    host=$(hostname -s)
    cpus=$(nproc)
    cat >"$dir/slurm.conf" <<EOF
ClusterName=affinebench
SlurmctldPort=$port
SlurmdPort=$((port + 1))
AccountingStoragePort=$((port + 2))
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
# for slurmdbd, the munge socket to authenticate with
AccountingStoragePass=$dir/munge/munge.socket
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
# SIGKILL 2 s after a cancel's SIGTERM (default 30 s): submitit's jobs ignore SIGTERM, so a
# cancelled job would otherwise finish the work it has left
KillWait=2
MpiDefault=none
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$(pid_file slurmctld)
SlurmdPidFile=$(pid_file slurmd)
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=4000 State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
    cat >"$dir/slurmdbd.conf" <<EOF
AuthType=auth/munge
AuthInfo=socket=$dir/munge/munge.socket
DbdHost=localhost
DbdPort=$((port + 2))
SlurmUser=root
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort=$((port + 3))
StorageUser=slurm
StoragePass=slurm
StorageLoc=slurm_acct_db
PidFile=$(pid_file slurmdbd)
LogFile=$dir/log/slurmdbd.log
EOF
    chmod 600 "$dir/slurmdbd.conf"
}

start() {
    if [[ -e $(pid_file munged) ]]; then
        echo "slurm-cluster: already started under $dir (stop it first)" >&2
        return 1
    fi
    mkdir -p "$dir"/{run,log,state,spool,munge,mysql}
    chmod a+x "$dir"  # munged and mariadbd run as their own users (mktemp -d makes it 700)
    chown munge:munge "$dir/munge"
    chmod 755 "$dir/munge"  # munged: clients need to reach its socket
    chown mysql:mysql "$dir/mysql"
    write_configs
    trap 'stop; exit 1' ERR  # a half-started cluster stops again
    export SLURM_CONF="$dir/slurm.conf"

    runuser -u munge -- munged --socket="$dir/munge/munge.socket" \
        --pid-file="$dir/munge/munged.pid" --log-file="$dir/munge/munged.log" \
        --seed-file="$dir/munge/munged.seed"
    ln -sf "$dir/munge/munged.pid" "$(pid_file munged)"
    wait_for 10 munged bash -c "munge -n -S '$dir/munge/munge.socket' | unmunge -S '$dir/munge/munge.socket'"

    local db=(--no-defaults --datadir="$dir/mysql/data" --socket="$dir/mysql/mysqld.sock")
    if [[ ! -d $dir/mysql/data ]]; then
        mariadb-install-db "${db[@]}" --user=mysql --auth-root-authentication-method=socket \
            >"$dir/log/mariadb-install.log" 2>&1
    fi
    runuser -u mysql -- mariadbd "${db[@]}" --port=$((port + 3)) --bind-address=127.0.0.1 \
        --pid-file="$dir/mysql/mariadbd.pid" --log-error="$dir/log/mariadbd.log" \
        </dev/null >/dev/null 2>&1 &
    ln -sf "$dir/mysql/mariadbd.pid" "$(pid_file mariadbd)"
    wait_for 30 mariadbd mariadb --no-defaults --socket="$dir/mysql/mysqld.sock" -e "select 1"
    mariadb --no-defaults --socket="$dir/mysql/mysqld.sock" <<EOF
CREATE DATABASE IF NOT EXISTS slurm_acct_db;
CREATE USER IF NOT EXISTS 'slurm'@'127.0.0.1' IDENTIFIED BY 'slurm';
CREATE USER IF NOT EXISTS 'slurm'@'localhost' IDENTIFIED BY 'slurm';
GRANT ALL ON slurm_acct_db.* TO 'slurm'@'127.0.0.1';
GRANT ALL ON slurm_acct_db.* TO 'slurm'@'localhost';
EOF

    slurmdbd
    wait_for 30 slurmdbd sacctmgr -n show cluster
    if [[ -z $(sacctmgr -n show cluster format=cluster) ]]; then
        sacctmgr -i add cluster affinebench >/dev/null
    fi
    slurmctld -i
    slurmd
    wait_for 30 "the node" bash -c '[[ $(sinfo -h -o %T) == idle ]]'
    echo "export SLURM_CONF=$dir/slurm.conf"
}

stop() {
    local name pid
    for name in "${daemons[@]}"; do
        [[ -e $(pid_file "$name") ]] || continue
        pid=$(cat "$(pid_file "$name")" 2>/dev/null || true)
        if [[ -n $pid ]] && kill "$pid" 2>/dev/null; then
            for _ in $(seq 100); do
                kill -0 "$pid" 2>/dev/null || break
                sleep 0.1
            done
            if kill -0 "$pid" 2>/dev/null; then
                echo "slurm-cluster: $name ($pid) did not stop; killing it" >&2
                kill -KILL "$pid" 2>/dev/null || true
            fi
        fi
        rm -f "$(pid_file "$name")"
    done
}

case $cmd in
    start) start ;;
    stop) stop ;;
    *) echo "usage: $0 start|stop [DIR]" >&2; exit 2 ;;
esac
