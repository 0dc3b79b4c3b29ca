#!/usr/bin/env bash
# Libraries know nothing of DDS: fails when ros2-client, rustdds or tokio is
# in the normal dependency tree of a library package. Run by .ci/run.
set -euo pipefail

LIBRARIES=(haltere_frames haltere_sensing rate_decoding fly_plant behaviour flight_control flight_sim haltere_sros2)
FORBIDDEN=(ros2-client rustdds tokio)

usage() {
    cat <<EOF
usage: scripts/check_dds_free.sh [PACKAGE...]

Checks that no library package of the workspace has ros2-client, rustdds or
tokio among its normal dependencies (dev- and build-dependencies do not
count), as \`cargo tree -p PACKAGE -e normal\` resolves them for that package
alone. DDS belongs in the node packages (*_node, haltere_ros, haltere_bag).

PACKAGE...  the packages to check; default: ${LIBRARIES[*]}

Exit status: 0 when every package is DDS-free, 1 when one is not (each
offending crate is named with the workspace crates it comes through),
2 on bad usage or when cargo tree fails.
EOF
}

case "${1:-}" in
    -h | --help) usage; exit 0 ;;
    -*) echo "check_dds_free.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
esac
if [ $# -gt 0 ]; then
    LIBRARIES=("$@")
fi

cd "$(dirname "${BASH_SOURCE[0]}")/.."

# cargo tree, offline when the registry cache has everything, else online.
tree() {
    cargo tree --offline --quiet "$@" 2>/dev/null || cargo tree --quiet "$@"
}

failed=0
for pkg in "${LIBRARIES[@]}"; do
    if ! deps=$(tree -p "$pkg" -e normal --prefix none); then
        echo "check_dds_free.sh: cargo tree -p $pkg failed" >&2
        exit 2
    fi
    # Lines read `name vX.Y.Z [(path)] [(*)]`; compare the name exactly.
    names=$(awk '{print $1}' <<<"$deps" | sort -u)
    bad=()
    for crate in "${FORBIDDEN[@]}"; do
        if grep -qx -- "$crate" <<<"$names"; then
            bad+=("$crate")
        fi
    done
    if [ ${#bad[@]} -eq 0 ]; then
        echo "ok    $pkg"
        continue
    fi
    failed=1
    # pkg's own dependencies, to say which of them brings each crate in.
    direct=$(tree -p "$pkg" -e normal --prefix none --depth 1 | tail -n +2 | awk '{print $1}' | sort -u)
    for crate in "${bad[@]}"; do
        # Every crate of pkg's graph that depends on `crate`, and `crate`.
        users=$(tree -p "$pkg" -e normal --prefix none -i "$crate" | awk '{print $1}' | sort -u)
        via=$(comm -12 <(echo "$direct") <(echo "$users") | paste -sd, - | sed 's/,/, /g')
        echo "FAIL  $pkg depends on $crate (via $via)"
    done
done

if [ "$failed" -ne 0 ]; then
    echo "check_dds_free.sh: libraries must know nothing of DDS; move the code that needs it into a node package" >&2
fi
exit "$failed"
