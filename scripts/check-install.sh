#!/bin/sh
# CI step (after make check): the runtime as a packager takes it.
#  1. make install-lib into a temporary prefix builds the runtime only (no
#     tools, tests or benchmarks, hence no Check, OSMesa, LAPACK or libjpeg);
#  2. the README's C example builds against the installed fm.pc both with
#     pkg-config --libs fm (libfm.so) and --static (libfm.a), and runs;
#  3. make uninstall removes every file install-lib put there;
#  4. CFLAGS and LDFLAGS given to make reach the compiler and the linker.
# Usage: sh scripts/check-install.sh (from the top of the tree; CC, MAKE and
# PKG_CONFIG from the environment). Exits non-zero on the first failure.
set -eu
MAKE=${MAKE:-make}
CC=${CC:-cc}
PKG_CONFIG=${PKG_CONFIG:-pkg-config}
jobs=$(nproc 2>/dev/null || echo 2)
tmp=$(mktemp -d "${TMPDIR:-/tmp}/fm-install.XXXXXX")
trap 'rm -rf "$tmp"' EXIT INT TERM
fail() { echo "check-install: $*" >&2; exit 1; }

# --- 1. install-lib -----------------------------------------------------------
prefix=$tmp/prefix
$MAKE -s -j"$jobs" BUILD="$tmp/build" PREFIX="$prefix" install-lib >/dev/null
for d in bin tests bench obj/src/face obj/src/trainer obj/tools; do
    [ ! -e "$tmp/build/$d" ] || fail "install-lib built $d"
done
for f in include/fm.h lib/libfm.a lib/libfm.so lib/libfm.so.0 lib/pkgconfig/fm.pc; do
    [ -e "$prefix/$f" ] || fail "install-lib did not install $f"
done
export PKG_CONFIG_PATH="$prefix/lib/pkgconfig"
version=$($PKG_CONFIG --modversion fm)

# --- 2. the README example, shared and static ----------------------------------
awk '/^```c$/ { inside = 1; next } inside && /^```/ { exit } inside { print }' README.md > "$tmp/example.c"
[ -s "$tmp/example.c" ] || fail "README.md has no \`\`\`c block"
# shellcheck disable=SC2046 # pkg-config prints several words on purpose
$CC -std=c99 -Wall -Wextra -Werror -o "$tmp/example-shared" "$tmp/example.c" $($PKG_CONFIG --cflags --libs fm)
# shellcheck disable=SC2046
$CC -std=c99 -Wall -Wextra -Werror -static -o "$tmp/example-static" "$tmp/example.c" \
    $($PKG_CONFIG --cflags --static --libs fm)
readelf -d "$tmp/example-shared" | grep -q 'NEEDED.*libfm\.so\.0' || fail "example-shared does not load libfm.so.0"
! readelf -d "$tmp/example-static" 2>/dev/null | grep -q NEEDED || fail "example-static is not static"
# 4 frames of a fixed pattern at the committed test model's size (2 MB covers them)
LC_ALL=C awk 'BEGIN { for (i = 0; i < 2000000; i++) printf "%c", (i / 7) % 200 + 32 }' > "$tmp/frames.gray" </dev/null
for kind in shared static; do
    out=$(LD_LIBRARY_PATH="$prefix/lib" "$tmp/example-$kind")
    case $out in "libfm $version;"*) ;; *) fail "example-$kind printed '$out', not libfm $version" ;; esac
    LD_LIBRARY_PATH="$prefix/lib" "$tmp/example-$kind" fixtures/runtime/hand-model.bin < "$tmp/frames.gray" > "$tmp/$kind.out" ||
        fail "example-$kind failed on fixtures/runtime/hand-model.bin"
done
cmp -s "$tmp/shared.out" "$tmp/static.out" || fail "the shared and static examples tracked differently"
[ "$(grep -c -e '^tracked:' -e '^lost$' "$tmp/shared.out")" -ge 4 ] || fail "the example did not report 4 frames"

# --- 3. uninstall ---------------------------------------------------------------
$MAKE -s BUILD="$tmp/build" PREFIX="$prefix" uninstall >/dev/null
left=$(find "$prefix" -type f -o -type l)
[ -z "$left" ] || fail "uninstall left: $left"

# --- 4. CFLAGS / LDFLAGS ----------------------------------------------------------
$MAKE -j"$jobs" BUILD="$tmp/flags" V=1 CFLAGS="-O1 -fstack-protector-strong" LDFLAGS="-Wl,-z,now" lib > "$tmp/flags.log"
grep -- ' -c ' "$tmp/flags.log" | grep -v -- '-O1 -fstack-protector-strong' && fail "a compile missed CFLAGS" || true
grep -q -- '-std=c99' "$tmp/flags.log" && grep -q -- '-ffp-contract=off' "$tmp/flags.log" ||
    fail "user CFLAGS replaced the project's required flags"
readelf -d "$tmp/flags/lib/libfm.so" | grep -q 'BIND_NOW\|FLAGS.*NOW' || fail "libfm.so is not linked -z now"
nm -D "$tmp/flags/lib/libfm.so" | grep -q __stack_chk_fail || fail "libfm.so has no stack protector"
echo "check-install: install-lib, README example (shared and static, libfm $version), uninstall, CFLAGS/LDFLAGS: ok"
