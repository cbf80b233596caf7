#!/bin/sh
# The include rules of docs/architecture.md, checked on the sources (make
# check runs it; about a second). The compiler already refuses a bare
# name outside a file's own folder (the roots are include/, src/ and tools/
# only, and the runtime sees include/ alone); this script checks what the
# roots cannot: which layer may include which, that the runtime's relative
# includes stay inside src/runtime/, and that an *_internal.h header is
# included by its own library (and tests) only.
# Usage: sh scripts/check-layers.sh   (from the top of the tree)
set -eu

top=$(pwd -P)

# May FILE include NAME (a quoted include, spelled as in the file)?
# Prints nothing when it may, else the reason.
verdict() { # FILE NAME
    f=$1 n=$2
    dir=${f%/*}
    case $n in
    fm.h) return 0 ;;
    esac
    case $f in
    src/runtime/*)
        # Relative to the file, and resolving inside src/runtime/.
        p=$dir/$n
        d=$(cd "${p%/*}" 2>/dev/null && pwd -P) || d=
        case $d/ in
        "$top"/src/runtime/*) test -f "$p" || echo "not a runtime file" ;;
        *) echo "the runtime includes only its own headers (relative to the file) and fm.h" ;;
        esac
        return 0 ;;
    esac
    # Same folder: a bare name.
    case $n in
    */*) ;;
    *) test -f "$dir/$n" || echo "a bare name must be in the file's own folder"; return 0 ;;
    esac
    case $n in
    ../tests/*) case $f in bench/*|fuzz/*) return 0 ;; esac ;;
    ../*|./*) echo "a relative path outside the runtime"; return 0 ;;
    esac
    # An *_internal.h header of another library: tests only.
    case $n in
    *_internal.h) case $f in tests/*) ;; *) echo "another library's internal header"; return 0 ;; esac ;;
    esac
    case $f in
    src/face/*) allowed='runtime/format/' ;;
    src/trainer/*) allowed='runtime/ face/' ;;
    tools/io/setup_fit.[ch]) allowed='runtime/geometry.h face/ trainer/' ;;
    tools/io/protocol.[ch]) allowed='runtime/geometry.h face/' ;;
    tools/io/*) allowed='runtime/geometry.h' ;;
    tools/detect/*) allowed='' ;;
    tools/render/*) allowed='runtime/geometry.h face/' ;;
    fuzz/*) allowed='runtime/ face/ io/' ;;
    tools/*|tests/*|bench/*|peers/*) return 0 ;;
    *) echo "a file outside the layers of docs/architecture.md"; return 0 ;;
    esac
    for a in $allowed; do
        case $n in "$a"*) return 0 ;; esac
    done
    echo "${dir#*/} may include only: fm.h${allowed:+ $allowed}"
}

files=$(find include src tools tests bench fuzz peers -type f \
        \( -name '*.c' -o -name '*.h' -o -name '*.cpp' \) | sort)
for f in $files; do
    grep -n '^[ 	]*#[ 	]*include[ 	]*"' "$f" | while IFS= read -r line; do
        ln=${line%%:*}
        n=$(printf '%s\n' "$line" | sed 's/^[^"]*"\([^"]*\)".*/\1/')
        why=$(verdict "$f" "$n")
        if [ -n "$why" ]; then
            echo "check-layers: $f:$ln: \"$n\": $why" >&2
            echo x
        fi
    done
done >"${TMPDIR:-/tmp}/check-layers.$$"
bad=$(wc -l <"${TMPDIR:-/tmp}/check-layers.$$")
rm -f "${TMPDIR:-/tmp}/check-layers.$$"
if [ "$bad" -ne 0 ]; then
    echo "check-layers: $bad include(s) against docs/architecture.md" >&2
    exit 1
fi
echo "check-layers: $(echo "$files" | wc -l) files, every include by its layer"
