#!/usr/bin/env bash
# Builds Debian's oneTBB (the version installed, from its Debian source package) with
# ThreadSanitizer into DIR/tbb-tsan, for `make tsan`: Debian's libtbb is not instrumented, so
# TSan cannot see the synchronization of its task queues and reports every hand-over of data
# between a thread that spawns work and one that runs it. The tests run against this library
# (LD_LIBRARY_PATH; same version, same headers). Idempotent: does nothing if it is built.
# Usage: tools/tsan_tbb.sh DIR
set -euo pipefail
DIR=$(realpath -m "${1:?usage: tsan_tbb.sh DIR}")
OUT="$DIR/tbb-tsan"
if [ -e "$OUT/lib/libtbb.so.12" ]; then exit 0; fi
VERSION=$(dpkg-query -W -f='${Version}' libtbb-dev)
WORK="$DIR/tbb-tsan-src"
rm -rf "$WORK" && mkdir -p "$WORK"
# the source package from Debian's archive, through a deb-src list of our own
LIST="$WORK/sources.list"
echo "deb-src http://deb.debian.org/debian bookworm main" > "$LIST"
APT=(-o "Dir::Etc::sourcelist=$LIST" -o "Dir::Etc::sourceparts=-" -o "Dir::State::Lists=$WORK/lists"
  -o "APT::Get::List-Cleanup=0")
mkdir -p "$WORK/lists/partial"
apt-get "${APT[@]}" update -qq
(cd "$WORK" && apt-get "${APT[@]}" source -qq "onetbb=$VERSION" > /dev/null 2>&1)
SRC=$(find "$WORK" -maxdepth 1 -type d -name 'onetbb-*' | head -1)
cmake -S "$SRC" -B "$WORK/build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTBB_TEST=OFF \
  -DTBB_SANITIZE=thread -DTBBMALLOC_BUILD=OFF -DTBB_EXAMPLES=OFF -DTBB_STRICT=OFF \
  -DCMAKE_CXX_FLAGS=-Wno-tsan -DCMAKE_INSTALL_PREFIX="$OUT" > /dev/null
cmake --build "$WORK/build" -j "$(nproc)" > /dev/null
cmake --install "$WORK/build" > /dev/null
rm -rf "$WORK"
echo "tsan_tbb: oneTBB $VERSION with ThreadSanitizer in $OUT"
