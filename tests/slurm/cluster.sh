#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for `make test-slurm` (the Slurm
# launcher tested against a real Slurm). Debian packages: slurm-wlm munge slurmdbd
# mariadb-server libpmix-dev. Everything it starts is tracked by PID under $SLURM_TEST_DIR
# and stopped by `cluster.sh stop`; the configs are generated there, /etc is not touched
# (except that munge needs its key in /etc/munge, which the package creates).
#
#   tests/slurm/cluster.sh start   # ~15 s; prints the environment to export
#   tests/slurm/cluster.sh stop
set -euo pipefail
DIR=${SLURM_TEST_DIR:-/tmp/erosion-slurm}
HOST=$(hostname -s)

need() { command -v "$1" >/dev/null || { echo "cluster.sh: $1 not found (apt-get install -y slurm-wlm munge slurmdbd mariadb-server libpmix-dev)" >&2; exit 2; }; }

wait_for() {  # wait_for SECONDS DESCRIPTION COMMAND...
  local limit=$1 what=$2; shift 2
  for _ in $(seq 1 $((limit * 4))); do "$@" >/dev/null 2>&1 && return 0; sleep 0.25; done
  echo "cluster.sh: $what did not come up within ${limit}s (logs in $DIR/log)" >&2; exit 1
}

write_configs() {
  mkdir -p "$DIR"/{etc,log,run,spool/ctld,spool/d,db,mysql}
  # the node line as slurmd sees this machine; memory: leave 1 GiB to the system
  local node; node=$(slurmd -C | head -1)
  local memory; memory=$(sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p' <<<"$node")
  node=$(sed "s/RealMemory=[0-9]*/RealMemory=$((memory - 1024))/; s/NodeName=[^ ]*/NodeName=$HOST/" <<<"$node")
  cat > "$DIR/etc/slurm.conf" <<CONF
ClusterName=erosion
SlurmctldHost=$HOST
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CryptoType=crypto/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
DefMemPerCPU=2048
MailProg=/bin/true
ReturnToService=2
SlurmctldPidFile=$DIR/run/slurmctld.pid
SlurmdPidFile=$DIR/run/slurmd.pid
SlurmctldLogFile=$DIR/log/slurmctld.log
SlurmdLogFile=$DIR/log/slurmd.log
StateSaveLocation=$DIR/spool/ctld
SlurmdSpoolDir=$DIR/spool/d
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
SchedulerType=sched/backfill
$node State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
  cat > "$DIR/etc/slurmdbd.conf" <<CONF
AuthType=auth/munge
DbdHost=localhost
SlurmUser=root
PidFile=$DIR/run/slurmdbd.pid
LogFile=$DIR/log/slurmdbd.log
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort=3306
StorageUser=slurm
StoragePass=slurm
StorageLoc=slurm_acct_db
CONF
  chmod 600 "$DIR/etc/slurmdbd.conf"
}

start() {
  for tool in munged mariadbd slurmdbd slurmctld slurmd sacctmgr; do need "$tool"; done
  write_configs
  export SLURM_CONF="$DIR/etc/slurm.conf"
  # munge, as user munge
  mkdir -p /run/munge /var/log/munge /var/lib/munge && chown munge:munge /run/munge /var/log/munge /var/lib/munge
  [ -f /etc/munge/munge.key ] || mungekey --create
  runuser -u munge -- /usr/sbin/munged --pid-file=/run/munge/munged.pid
  cp /run/munge/munged.pid "$DIR/run/munged.pid"
  # mariadb in its own data directory (socket, pid and log where user mysql may write)
  chown -R mysql:mysql "$DIR/db" "$DIR/mysql"
  if [ ! -d "$DIR/db/mysql" ]; then
    mariadb-install-db --user=mysql --datadir="$DIR/db" >"$DIR/log/mariadb-install.log" 2>&1
  fi
  /usr/sbin/mariadbd --user=mysql --datadir="$DIR/db" --socket="$DIR/mysql/mysqld.sock" \
    --pid-file="$DIR/mysql/mariadbd.pid" --port=3306 --bind-address=127.0.0.1 \
    --log-error="$DIR/mysql/mariadb.log" >/dev/null 2>&1 &
  wait_for 30 mariadb mariadb --socket="$DIR/mysql/mysqld.sock" -e "select 1"
  cp "$DIR/mysql/mariadbd.pid" "$DIR/run/mariadbd.pid"
  mariadb --socket="$DIR/mysql/mysqld.sock" -e "CREATE USER IF NOT EXISTS 'slurm'@'localhost' IDENTIFIED BY 'slurm'; CREATE USER IF NOT EXISTS 'slurm'@'127.0.0.1' IDENTIFIED BY 'slurm'; GRANT ALL ON slurm_acct_db.* TO 'slurm'@'localhost'; GRANT ALL ON slurm_acct_db.* TO 'slurm'@'127.0.0.1'; FLUSH PRIVILEGES;"
  # slurmdbd, then the controller and the node daemon
  slurmdbd  # reads slurmdbd.conf beside $SLURM_CONF
  wait_for 30 slurmdbd sacctmgr -n list cluster
  sacctmgr -i add cluster erosion >/dev/null 2>&1 || true
  slurmctld -f "$SLURM_CONF"
  slurmd -f "$SLURM_CONF"
  wait_for 30 "an idle node" bash -c "sinfo -h -o %T | grep -qx idle"
  echo "export SLURM_CONF=$SLURM_CONF"
}

stop() {
  for daemon in slurmd slurmctld slurmdbd mariadbd munged; do
    local pidfile="$DIR/run/$daemon.pid"
    [ -f "$pidfile" ] || continue
    local pid; pid=$(cat "$pidfile")
    kill "$pid" 2>/dev/null || true
    for _ in $(seq 1 40); do kill -0 "$pid" 2>/dev/null || break; sleep 0.25; done
    kill -9 "$pid" 2>/dev/null || true
    rm -f "$pidfile"
  done
}

case "${1:-}" in
  start) start ;;
  stop) stop ;;
  *) echo "usage: $0 start|stop" >&2; exit 2 ;;
esac
