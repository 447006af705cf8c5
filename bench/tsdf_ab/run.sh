#!/usr/bin/env bash
# In-process A/B of the TSDF integrator: the revision REV's (A) against the working
# tree's (B), on a synthetic survey (main.cpp), both in one process, in turn.
# Prints whether the grids are bit-for-bit the same and each side's time; exits 1 if not
# the same. Usage: bench/tsdf_ab/run.sh REV   (AB_TURNS=N turns per side, default 3)
set -euo pipefail
rev=${1:?usage: bench/tsdf_ab/run.sh REV}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
work=$(mktemp -d /tmp/strata-tsdf-ab.XXXXXX)
trap 'rm -rf "$work"' EXIT
for side in a b; do mkdir -p "$work/$side/src" "$work/$side/include/strata/mapping"; done
for f in $(git -C "$root" ls-tree --name-only "$rev" mapping/src/ | grep '/tsdf_'); do
  git -C "$root" show "$rev:$f" > "$work/a/src/$(basename "$f")"
done
git -C "$root" show "$rev:mapping/include/strata/mapping/tsdf_volume.h" \
  > "$work/a/include/strata/mapping/tsdf_volume.h"
cp "$root"/mapping/src/tsdf_* "$work/b/src/"
cp "$root/mapping/include/strata/mapping/tsdf_volume.h" "$work/b/include/strata/mapping/"
cp "$here"/*.h "$here"/*.cpp "$here"/*.inc "$work/"
flags=(-std=c++20 -O2 -g -DNDEBUG -ffp-contract=off -isystem /usr/include/eigen3
       -isystem /usr/include/Imath -DOPENVDB_ABI_VERSION_NUMBER=10 -DOPENVDB_USE_DELAYED_LOADING -w)
cd "$work"
g++ "${flags[@]}" -Ia/include -c side_a.cpp -o a.o &
g++ "${flags[@]}" -Ib/include -c side_b.cpp -o b.o
wait
g++ "${flags[@]}" main.cpp a.o b.o -o tsdf_ab -lopenvdb -lImath-3_1 -ltbb -lpthread
./tsdf_ab
