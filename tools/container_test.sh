#!/bin/bash
# make container-test: build the image of docker/Dockerfile and walk the demo in it, then
# under compose (one container per node), and check both logs on the host with the
# project's own report. Brings up what it needs, each only if missing: podman and runc
# (Debian's), podman-compose (PyPI's), a containers.conf, the Debian base image (pulled, else made by debootstrap)
# and the wheelhouse of requirements.txt. Ends non-zero with one line naming the step.
set -u
cd "$(dirname "$0")/.."
ROOT=$(pwd)
CACHE=${BIPED_CONTAINER_CACHE:-/var/tmp/biped-container}
IMAGE=biped:latest
BASE=debian:bookworm-slim
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
STAMP=$(date +%Y%m%d-%H%M%S)
RUN_ONE=runs/container-$STAMP
RUN_COMPOSE=runs/compose-$STAMP
RUN_HOST=runs/host-$STAMP
LOG=$CACHE/container-test-$STAMP.log
mkdir -p "$CACHE" runs
: > "$LOG"

fail() { echo "container-test: failed: $1 (the output: $LOG)" >&2; exit 1; }
step() { echo "container-test: $1" >&2; }
quiet() { "$@" >> "$LOG" 2>&1; }

# 1. podman and runc (crun refuses this kind of machine's cgroups in hybrid mode), and
#    podman-compose from PyPI: Debian's 1.0.3 cannot run a service on the host network
#    (it adds a second network: podman-compose issues #397, #1186)
if ! command -v podman >/dev/null || ! command -v runc >/dev/null; then
    step "installing podman and runc (apt)"
    [ "$(id -u)" = 0 ] || fail "podman and runc are missing and this is not root"
    quiet apt-get install -y podman runc || fail "apt-get install podman runc"
fi
COMPOSE_VENV=$CACHE/compose-venv
PC=$COMPOSE_VENV/bin/podman-compose
if [ ! -x "$PC" ]; then
    step "installing podman-compose 1.5.0 (PyPI) into $COMPOSE_VENV"
    quiet python3 -m venv "$COMPOSE_VENV" && quiet "$COMPOSE_VENV/bin/pip" install \
        podman-compose==1.5.0 || fail "pip install podman-compose"
fi
# 2. containers.conf: runc, and no default ulimits (setrlimit is not permitted here)
export CONTAINERS_CONF=$CACHE/containers.conf
printf '[containers]\ndefault_ulimits = []\n\n[engine]\nruntime = "runc"\n' > "$CONTAINERS_CONF"
# 3. the base image
if ! podman image exists "$BASE"; then
    if ! timeout 60 podman pull -q "docker.io/library/$BASE" >> "$LOG" 2>&1; then
        step "no registry serves $BASE: making it with debootstrap"
        ROOTFS=$CACHE/rootfs-bookworm
        if [ ! -x "$ROOTFS/bin/sh" ]; then
            command -v debootstrap >/dev/null || quiet apt-get install -y debootstrap || \
                fail "apt-get install debootstrap"
            rm -rf "$ROOTFS"
            quiet debootstrap --variant=minbase bookworm "$ROOTFS" "$MIRROR" || fail "debootstrap"
        fi
        tar -C "$ROOTFS" -c . | quiet podman import - "$BASE" || fail "podman import of the rootfs"
    fi
fi
# 4. the wheelhouse (the pinned wheels; a container here reaches no Python index)
WHEELS=$CACHE/wheelhouse
SUM=$(sha256sum requirements.txt | cut -d' ' -f1)
if [ "$(cat "$WHEELS/.requirements" 2>/dev/null)" != "$SUM" ]; then
    step "downloading the wheels of requirements.txt into $WHEELS"
    mkdir -p "$WHEELS"
    PY=python3.11; [ -x .venv/bin/python ] && PY=.venv/bin/python
    quiet "$PY" -m pip download --disable-pip-version-check -r requirements.txt -d "$WHEELS" \
        || fail "pip download -r requirements.txt"
    echo "$SUM" > "$WHEELS/.requirements"
fi
# 5. the image, set up by make setup inside it
step "building $IMAGE (make setup inside; a few minutes)"
t0=$(date +%s)
quiet podman build --network host -v "$WHEELS:/wheelhouse:ro" --build-arg BASE="$BASE" \
    -f docker/Dockerfile -t "$IMAGE" . || fail "podman build"
step "built in $(( $(date +%s) - t0 )) s"

report_ok() {   # the log of $1 reads as complete and its report rebuilds on the host
    quiet .venv/bin/biped report "$1/run.mcap" --out "$1/report-host" || \
        fail "the report of $1/run.mcap on the host"
}
set +u; . tools/env.sh; set -u             # (the workspace's setup files read unset names)
# 6. the demo in one container, its log in a folder of the host
step "the demo in one container -> $RUN_ONE"
mkdir -p "$RUN_ONE"
quiet podman run --rm --network host -v "$ROOT/$RUN_ONE:/runs/demo" "$IMAGE" \
    biped-ros launch --scenario ros_ws/src/biped_bringup/config/demo_scenario.yaml \
    --out /runs/demo --report --domain-id 91 || fail "the demo in the container"
report_ok "$RUN_ONE"
grep -q '"status": "STEP_LIMIT"' "$RUN_ONE/run.json" || fail "the container's demo did not end STEP_LIMIT"
# 7. the same demo on the host: the step tables agree to the last printed digit. The host's
#    run drops what of this shell's environment chooses the numerical kernels (OPENBLAS_*,
#    GOTO_*, OMP_*, MKL_*, NUMBA_*), as the containers never see it: OpenBLAS's Haswell
#    kernels (OPENBLAS_CORETYPE=Haswell, set on some machines) round differently from those
#    it picks for this CPU itself, by 1e-13 in the first state of the demo (2026-12-24).
KERNEL_VARS=$(env | sed -n 's/^\(\(OPENBLAS\|GOTO\|OMP\|MKL\|NUMBA\)_[A-Za-z0-9_]*\)=.*/\1/p' | sort)
UNSET=()
for v in $KERNEL_VARS; do UNSET+=(-u "$v"); done
step "the demo on the host -> $RUN_HOST${KERNEL_VARS:+ (without $(echo $KERNEL_VARS))}"
quiet env "${UNSET[@]}" biped-ros launch --scenario ros_ws/src/biped_bringup/config/demo_scenario.yaml \
    --out "$RUN_HOST" --report || fail "the demo on the host"
diff "$RUN_ONE/report/steps.md" "$RUN_HOST/report/steps.md" >> "$LOG" 2>&1 || \
    fail "the container's step table differs from the host's"
# 8. compose: one container per node, the scenario's calls from a client container
step "the demo under podman-compose -> $RUN_COMPOSE"
mkdir -p "$RUN_COMPOSE"
export BIPED_RUN_DIR=$ROOT/$RUN_COMPOSE BIPED_IMAGE=$IMAGE
quiet "$PC" -f docker/compose.yaml up --exit-code-from scenario || \
    { quiet "$PC" -f docker/compose.yaml down; fail "podman-compose up (the scenario service)"; }
quiet "$PC" -f docker/compose.yaml down
report_ok "$RUN_COMPOSE"
diff "$RUN_COMPOSE/report-host/steps.md" "$RUN_HOST/report/steps.md" >> "$LOG" 2>&1 || \
    fail "the compose run's step table differs from the host's"
rm -rf "$RUN_HOST"
# the project's images an earlier build left untagged (this build replaced them)
quiet podman image prune -f --filter label=org.biped-gait-transitions.image=biped
step "passed: $RUN_ONE and $RUN_COMPOSE hold the two runs"
