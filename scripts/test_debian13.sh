#!/usr/bin/env bash
# Builds and tests motionstream on Debian 13 (LibTorch 2.6, oneDNN 3) as a new user on a
# cluster node would: in a Debian 13 root made with Debian's debootstrap, packages from
# Debian only, plain CMake as an unprivileged user (no setup.sh), then the test suite.
# Needs root (debootstrap, chroot, mounts); this machine's own packages are not touched.
#   --root DIR         the Debian 13 root (made when missing; kept for the next run)
#                      default /var/tmp/motionstream-debian13, -cuda with --cuda
#   --cuda             the CUDA LibTorch (contrib, non-free: libtorch-cuda-dev,
#                      nvidia-cuda-toolkit, libnccl-dev): builds without a GPU; the tests
#                      then run on the CPU
#   --cxx-standard N   C++ standard of the build (default CMakeLists.txt's, 17; 20 builds
#                      too, as LibTorch's newest headers need)
#   --build-only       configure and build, no tests
#   --no-sample-data   run the suite as on a fresh clone (the sample-data tests skip)
#   --mirror URL       Debian mirror (default http://deb.debian.org/debian)
# Arguments after -- go to ctest (e.g. -- -L unit). Prints a summary: build and test wall
# times, tests passed, failed and skipped per label, and, where this machine has a build in
# build/, whether a checkpoint written here reads there with the same metrics.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$(pwd)
root=""
cuda=0
standard=""
build_only=0
sample_data=1
mirror=http://deb.debian.org/debian
ctest_args=()
while (($#)); do
  case "$1" in
    --root) root=$2; shift ;;
    --cuda) cuda=1 ;;
    --cxx-standard) standard=$2; shift ;;
    --build-only) build_only=1 ;;
    --no-sample-data) sample_data=0 ;;
    --mirror) mirror=$2; shift ;;
    --) shift; ctest_args=("$@"); break ;;
    *) echo "test_debian13.sh: unknown option '$1' (see the comment at its top)" >&2; exit 2 ;;
  esac
  shift
done
if [ "$(id -u)" -ne 0 ]; then
  echo "test_debian13.sh: needs root (debootstrap, chroot and bind mounts); skipped" >&2
  exit 2
fi
for tool in debootstrap chroot mount; do
  command -v "$tool" > /dev/null || { echo "test_debian13.sh: no $tool (apt-get install debootstrap)" >&2; exit 2; }
done
flavour=$([ "$cuda" = 1 ] && echo cuda || echo cpu)
[ -n "$root" ] || root=/var/tmp/motionstream-debian13$([ "$cuda" = 1 ] && echo -cuda || true)

packages=(cmake ninja-build g++ ccache pkg-config libopenblas0-openmp libdnnl-dev libeigen3-dev libyaml-cpp-dev
  libcxxopts-dev libhdf5-dev nlohmann-json3-dev libspdlog-dev libfmt-dev zlib1g-dev libgtest-dev libre2-dev
  libutf8proc-dev libprotobuf-dev libzip-dev libjemalloc-dev libcpp-httplib-dev)
if ((cuda)); then
  components=main,contrib,non-free
  packages+=(libtorch-cuda-dev libgloo-cuda-dev nvidia-cuda-toolkit libnccl-dev)
else
  components=main
  packages+=(libtorch-dev libgloo-dev chromium nodejs npm ca-certificates)  # chromium, node: the browser tests
fi

start=$(date +%s)
if [ ! -x "$root/usr/bin/apt-get" ]; then
  echo "test_debian13.sh: making a Debian 13 root at $root"
  debootstrap --variant=minbase --components="$components" trixie "$root" "$mirror" > "$root.debootstrap.log" 2>&1 ||
    { echo "test_debian13.sh: debootstrap failed, see $root.debootstrap.log" >&2; exit 1; }
fi
mounted=()
cleanup() {
  for ((i = ${#mounted[@]} - 1; i >= 0; i--)); do umount -l "${mounted[i]}" 2> /dev/null || true; done
}
trap cleanup EXIT
bind() {  # bind <source> <target inside the root> [ro]
  mkdir -p "$root$2"
  mountpoint -q "$root$2" && return
  mount --bind "$1" "$root$2"
  mounted+=("$root$2")
  [ "${3:-}" != ro ] || mount -o remount,bind,ro "$root$2"
}
bind /proc /proc
bind /sys /sys
bind /dev /dev
bind /dev/pts /dev/pts
cp /etc/resolv.conf "$root/etc/resolv.conf"
echo "deb $mirror trixie ${components//,/ }" > "$root/etc/apt/sources.list"
in_root() { chroot "$root" /usr/bin/env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin HOME=/root LANG=C.UTF-8 "$@"; }
missing=$(in_root dpkg-query -W -f='${Package} ${Status}\n' "${packages[@]}" 2> /dev/null | grep -c "install ok installed" || true)
if [ "$missing" != "${#packages[@]}" ]; then
  echo "test_debian13.sh: installing ${#packages[@]} packages in the root"
  in_root apt-get update -qq
  # nvidia-cudnn (a dependency of libtorch-cuda) downloads cuDNN from NVIDIA once its
  # licence is agreed to; declined, it installs nothing and needs no network.
  ((!cuda)) || echo "nvidia-cudnn nvidia-cudnn/question select I Decline" | in_root debconf-set-selections
  in_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${packages[@]}" > "$root.apt.log" 2>&1 ||
    { echo "test_debian13.sh: apt-get install failed, see $root.apt.log" >&2; exit 1; }
fi
{ in_root dpkg-query -W -f='${db:Status-Abbrev} ${Package} ${Version}\n' libtorch-dev libtorch-cuda-dev libdnnl-dev g++ cmake \
  nvidia-cuda-toolkit libnccl-dev 2> /dev/null || true; } | sed -n 's/^ii  */test_debian13.sh: /p'
if ((cuda)) && ! in_root sh -c 'ldconfig -p | grep -q "libcudnn.so.9 "'; then
  # Without cuDNN the CUDA LibTorch does not load. This root gets a stand-in libcudnn.so.9
  # whose functions abort: enough to link and to run everything that never reaches cuDNN
  # (every CPU path; there is no GPU here anyway).
  echo "test_debian13.sh: no cuDNN (NVIDIA's download): a stand-in libcudnn.so.9 whose functions abort"
  in_root bash -c 'set -euo pipefail
    nm -D --undefined-only /usr/lib/x86_64-linux-gnu/libtorch_cuda.so.2* | awk "{print \$2}" |
      sed -n "s/@libcudnn\.so\.9\$//p" | sort -u |
      while read -r name; do echo "void $name(void) { abort(); }"; done > /tmp/cudnn_stand_in.c
    sed -i "1i #include <stdlib.h>" /tmp/cudnn_stand_in.c
    echo "libcudnn.so.9 { global: *; };" > /tmp/cudnn_stand_in.map
    gcc -shared -fPIC -o /usr/local/lib/libcudnn.so.9 -Wl,-soname,libcudnn.so.9 \
      -Wl,--version-script=/tmp/cudnn_stand_in.map /tmp/cudnn_stand_in.c
    ldconfig'
fi
prepared=$(date +%s)

# The working tree as a clone would have it (tracked and untracked files that git does
# not ignore), owned by an unprivileged user who builds and tests it.
in_root id builder > /dev/null 2>&1 || in_root useradd --create-home --shell /bin/bash builder
home=/home/builder
tree=$home/motionstream
mkdir -p "$root$tree"
# Into the root's tree: new and changed files, stamped with the time of this copy so that
# the build there sees them changed (a copy keeping their own times could be older than
# objects built since, and leave those stale); unchanged files untouched; files the tree
# no longer has removed. The builds and the browser tests' node modules stay.
stage=$root$home/tree.new
rm -rf "$stage" && mkdir -p "$stage"
git ls-files -z --cached --others --exclude-standard | while IFS= read -r -d '' f; do [ -e "$f" ] && printf '%s\0' "$f"; done |
  tar --null -T - -cf - | tar -C "$stage" -xf -
(cd "$stage" && find . -type f -print0) | while IFS= read -r -d '' f; do
  cmp -s "$stage/$f" "$root$tree/$f" || { mkdir -p "$(dirname "$root$tree/$f")" && cp "$stage/$f" "$root$tree/$f"; }
done
(cd "$root$tree" && find . \( -path './build-debian13-*' -o -path ./tests/browser/node_modules \) -prune -o -type f -print0) |
  while IFS= read -r -d '' f; do [ -e "$stage/$f" ] || rm -f "$root$tree/$f"; done
rm -rf "$stage"
in_root chown -R builder:builder "$tree"
as_builder() {
  chroot --userspec=builder:builder "$root" /usr/bin/env -i PATH=/usr/bin:/bin HOME=$home LANG=C.UTF-8 \
    OMP_WAIT_POLICY=PASSIVE MS_SHARED_DATA="${shared_inside:-}" MS_REQUIRE_SAMPLE_DATA="${require:-}" \
    bash -c "cd $tree && $1"
}
shared_inside=""
require=""
if ((sample_data)); then
  shared=${MS_SHARED_DATA:-$repo/../shared/data}
  if [ -f "$shared/SOURCES.md" ]; then
    bind "$(cd "$shared" && pwd)" "$home/sample-data" ro
    shared_inside=$home/sample-data
    require=1
  else
    echo "test_debian13.sh: no sample data at $shared (MS_SHARED_DATA): those tests skip"
  fi
fi

build=build-debian13-$flavour
echo "test_debian13.sh: building in $root$tree/$build (C++${standard:-17})"
as_builder "cmake -S . -B $build -G Ninja -DCMAKE_BUILD_TYPE=Release ${standard:+-DCMAKE_CXX_STANDARD=$standard} > $build.configure.log 2>&1 || { cat $build.configure.log; exit 1; }; grep -E 'oneDNN|NCCL|Torch' $build.configure.log | sed 's/^/cmake: /'"
as_builder "ninja -k 0 -C $build > $build.log 2>&1 || { grep -A12 -E '^FAILED' $build.log | grep -E '^FAILED|error' | head -40; exit 1; }"
built=$(date +%s)
echo "test_debian13.sh: root and packages $((prepared - start)) s, build $((built - prepared)) s"
((build_only)) && exit 0

if ((!cuda)); then
  # npm checks the registry's certificate against this machine's bundle too (a proxy's
  # authority may be in it only).
  cp /etc/ssl/certs/ca-certificates.crt "$root/etc/ssl/host-ca-certificates.crt"
  as_builder "[ -d tests/browser/node_modules/playwright-core ] ||
    NODE_EXTRA_CA_CERTS=/etc/ssl/host-ca-certificates.crt npm ci --prefix tests/browser --no-audit --no-fund --silent" ||
    echo "test_debian13.sh: npm ci failed: the browser tests skip"
fi
status=0
as_builder "ctest --test-dir $build -j 2 --output-on-failure --output-junit $tree/$build/results.xml ${ctest_args[*]:-} > $build.ctest.log 2>&1" || status=$?
finished=$(date +%s)
tail -n 25 "$root$tree/$build.ctest.log" | sed -n '/tests passed\|tests failed/,$p'
# Counts per label, from ctest's JUnit file and its listing of the labels.
cat > "$root/tmp/count_labels.py" << 'EOF'
import json, subprocess, sys, xml.etree.ElementTree as ET
listing = json.loads(subprocess.run(["ctest", "--test-dir", sys.argv[2], "--show-only=json-v1"],
                                    capture_output=True, text=True).stdout)
labels = {t["name"]: p["value"][0] for t in listing.get("tests", []) for p in t.get("properties", [])
          if p["name"] == "LABELS"}
counts = {}
for case in ET.parse(sys.argv[1]).getroot().iter("testcase"):
    status = case.get("status", "run")
    if status in ("notrun", "disabled") or case.find("skipped") is not None:
        kind = "skipped"
    elif status == "fail" or case.find("failure") is not None:
        kind = "failed"
    else:
        kind = "passed"
    counts.setdefault(labels.get(case.get("name"), "unlabelled"), {"passed": 0, "failed": 0, "skipped": 0})[kind] += 1
for label, n in sorted(counts.items()):
    print(f"test_debian13.sh: {label}: {n['passed']} passed, {n['failed']} failed, {n['skipped']} skipped")
EOF
as_builder "python3 /tmp/count_labels.py $build/results.xml $build" || true
# A checkpoint written with LibTorch 2.6 read by this machine's build (1.13 on Debian 12):
# the tokenizer's reconstruction metrics on both sides. The other way round is the suite's
# CheckpointPortability test on its 1.13 fixture.
host_binary=$repo/build/motionstream
if ((!cuda)) && [ -x "$host_binary" ]; then
  as_builder "rm -rf /tmp/portability && mkdir /tmp/portability && cd /tmp/portability &&
    ~/motionstream/$build/motionstream synth --out data --clips 60 --sequences 0 --seed 1 > /dev/null &&
    ~/motionstream/$build/motionstream train tokenizer --run-dir run --set data.root=data --set train.tokenizer.steps=3 \
      --set train.tokenizer.validate_every=0 > /dev/null 2>&1 &&
    ~/motionstream/$build/motionstream eval reconstruction --run-dir run --set data.root=data --split train > /dev/null 2>&1"
  here=$(mktemp -d)
  cp -r "$root/tmp/portability/." "$here"
  (cd "$here" && rm -rf run/eval && "$host_binary" eval reconstruction --run-dir run --set data.root=data --split train > /dev/null 2>&1)
  python3 - "$root/tmp/portability/run/eval/reconstruction.json" "$here/run/eval/reconstruction.json" "$host_binary" << 'EOF' ||
import json, sys
theirs, ours = (json.load(open(f)) for f in sys.argv[1:3])
keys = [k for k, v in theirs.items() if isinstance(v, float) and "seconds" not in k]
worst = max(abs(theirs[k] - ours[k]) / max(1.0, abs(theirs[k])) for k in keys)
print(f"test_debian13.sh: a tokenizer checkpoint of this build read by {sys.argv[3]}: {len(keys)} metrics agree within {worst:.1e}")
sys.exit(0 if worst < 1e-6 else 1)
EOF
    { echo "test_debian13.sh: the 2.6 checkpoint gives other metrics with $host_binary" >&2; status=1; }
  rm -rf "$here"
fi
echo "test_debian13.sh: $flavour, C++${standard:-17}: tests $((finished - built)) s, exit $status (log: $root$tree/$build.ctest.log)"
exit "$status"
