#!/usr/bin/env bash
# Runs the README's commands on a machine that has nothing: builds a minimal Debian 12
# root with mmdebstrap (--variant=apt), puts a clean clone of a commit into it and runs
# the commands inside it as root (chroot, /proc and /dev mounted), so that their own
# apt-get installs everything they need. Prints each step's time; exits non-zero on any
# failure; unmounts and removes the root at the end, also when interrupted.
#
#   bash scripts/fresh_root.sh --configure      # fast form (CI): both commands install
#                                               # their packages and configure their builds
#   bash scripts/fresh_root.sh --full           # both commands end to end: main.sh with
#                                               # a short run, then the whole test suite
#
# Options: --commit REV (default HEAD; committed work only), --steps N (main.sh's
# training steps in the full form, default 1500, after a seed phase of 500), --keep (leave the root for a look; it
# is removed with `umount -R ROOT/proc ROOT/dev; rm -rf ROOT`), --no-apt-cache (download
# every package; by default the host's apt archive folder is shared, which saves the
# downloads and changes nothing else). Needs root, mmdebstrap and git (scripts/packages.txt).
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
mode="" commit=HEAD steps=1500 keep=0 apt_cache=1
while [ "$#" -gt 0 ]; do
  case "$1" in
    --configure) mode=configure; shift ;;
    --full) mode=full; shift ;;
    --commit) commit=$2; shift 2 ;;
    --steps) steps=$2; shift 2 ;;
    --keep) keep=1; shift ;;
    --no-apt-cache) apt_cache=0; shift ;;
    *) echo "error: unknown option '$1' (see the head of $0)" >&2; exit 2 ;;
  esac
done
[ -n "$mode" ] || { echo "error: say --configure or --full (see the head of $0)" >&2; exit 2; }
[ "$(id -u)" -eq 0 ] || { echo "error: fresh_root.sh runs as root (mmdebstrap, mount, chroot)" >&2; exit 1; }
for tool in mmdebstrap git; do
  command -v "$tool" >/dev/null || { echo "error: $tool is missing: apt-get install mmdebstrap git" >&2; exit 1; }
done
sha="$(git -C "$repo" rev-parse --verify "$commit^{commit}")"

# The host's apt sources serve the root as well.
sources=/etc/apt/sources.list.d/debian.sources
[ -f "$sources" ] || sources=/etc/apt/sources.list
[ -f "$sources" ] || { echo "error: no apt sources on this machine ($sources)" >&2; exit 1; }

root="$(mktemp -d "${TMPDIR:-/var/tmp}/bmpc-fresh-root.XXXXXX")"
mounted=()
cleanup() {
  local code=$? m
  trap - EXIT INT TERM
  # An interrupted command and everything it started (its own session) end first.
  if [ -n "$child" ]; then pkill -KILL -s "$child" 2>/dev/null || true; wait 2>/dev/null || true; fi
  for ((m = ${#mounted[@]} - 1; m >= 0; --m)); do umount -R "${mounted[m]}" 2>/dev/null || umount -lR "${mounted[m]}" || true; done
  if [ "$keep" = 1 ]; then
    echo "== kept $root"
  elif grep -q " $root/" /proc/mounts; then
    # Never remove through a mount point: /dev and the apt cache are the host's own.
    echo "error: $root still has mounts; not removed" >&2
    code=1
  else
    rm -rf --one-file-system "$root"
  fi
  exit "$code"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

elapsed() { echo "$(( $(date +%s) - $1 )) s"; }
started=$(date +%s)
step() {  # name command...: runs a step, with its time
  local t0
  t0=$(date +%s)
  echo "== $1"
  "${@:2}"
  echo "== $1: $(elapsed "$t0")"
}
bind() {  # host-folder root-folder
  mkdir -p "$2"
  mount --rbind "$1" "$2"
  mount --make-rslave "$2"
  mounted+=("$2")
}

make_root() {
  mmdebstrap --variant=apt --quiet bookworm "$root" "$sources"
  mount -t proc proc "$root/proc"
  mounted+=("$root/proc")
  mount -t sysfs sysfs "$root/sys"  # OpenMPI's topology
  mounted+=("$root/sys")
  bind /dev "$root/dev"
  if [ "$apt_cache" = 1 ] && [ -d /var/cache/apt/archives ]; then bind /var/cache/apt/archives "$root/var/cache/apt/archives"; fi
}
clone() {
  git clone --quiet --no-hardlinks "$repo" "$root/work/bmpc"
  git -C "$root/work/bmpc" checkout --quiet --detach "$sha"
  # The clone's files only: no git inside the root.
  rm -rf "$root/work/bmpc/.git"
}
child=""
inside() {  # a command line, run by bash in the root's /work/bmpc with a clean environment
  chroot "$root" /usr/bin/env -i HOME=/root TERM=dumb LANG=C.UTF-8 CI="${CI:-}" \
    PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    setsid bash -c "cd /work/bmpc && $1" &
  child=$!  # setsid does not fork here (no job control): the session's id is this pid
  wait "$child"  # in the background, so that an interrupt is handled at once
}

echo "== fresh root for ${sha:0:12} in $root ($mode)"
step "minimal Debian 12 root" make_root
step "clean clone of ${sha:0:12}" clone
if [ "$mode" = configure ]; then
  step "main.sh: install and configure" inside "BMPC_CONFIGURE_ONLY=1 bash scripts/main.sh"
  step "test.sh: install and configure" inside \
    "BMPC_CONFIGURE_ONLY=1 BMPC_TEST_STAGES='release tooling sanitize fuzz aarch64' bash scripts/test.sh"
else
  # A seed phase of 500 steps, so that a short run also pretrains, plans and updates.
  step "main.sh: install, build, train $steps steps" inside \
    "bash scripts/main.sh --steps $steps --seed-steps 500 --eval-every $steps --eval-episodes 1 --checkpoint-every $steps"
  inside "test -s out/cartpole-swingup/metrics.csv && test -s out/cartpole-swingup/curves.png && test -s out/cartpole-swingup/checkpoint.bin"
  step "test.sh: install, build, run every test" inside \
    "BMPC_TEST_STAGES='release tooling sanitize fuzz aarch64' bash scripts/test.sh"
fi
echo "== fresh root passed ($mode): $(elapsed "$started") in all"
