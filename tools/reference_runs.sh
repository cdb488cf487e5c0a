#!/usr/bin/env bash
# Runs the reference set of issue 21 (a restructuring must leave their output unchanged, less
# timings) into OUT: the default scene, the Table 1 duct at dx = 2 um, a shortened default scene
# on the hub with a checkpoint and its resume, and a Python-DEM run on both coupling paths.
#   tools/reference_runs.sh BUILD_DIR OUT_DIR
# Compare two such directories with tools/compare_runs.py (for each sub-directory).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$(cd "$1" && pwd)"
out="$2"
mkdir -p "$out"
co="$build/coordinator"
"$co" run --out "$out/default" --quiet
"$co" run "$here/scenes/validation/duct_dx2.pbtxt" --out "$out/duct" --quiet
short="$out/short.pbtxt"
sed 's/time { duration: 2e-3 }.*/time { steps: 3000 }/; s/field_interval: 10000/field_interval: 1000/' \
  "$here/scenes/default.pbtxt" > "$short"
"$co" run "$short" --out "$out/checkpointed" --coupling hub --checkpoint-every 1200 --quiet
cp -r "$out/checkpointed" "$out/resumed"
"$co" resume "$out/resumed" --coupling hub --quiet
py="$out/python.pbtxt"
cat > "$py" <<'SCENE'
name: "two spheres in a duct, Python DEM"
domain { size { x: 24e-6 y: 12e-6 z: 12e-6 } periodic_x: true }
gravity { z: -9.81 }
fluid { density: 1000 kinematic_viscosity: 1e-6 dx: 1e-6 tau: 0.8 pressure_gradient { x: 1e6 } }
particles {
  normal_stiffness: 20 restitution: 0.5 friction: 0.3
  particle { radius: 2.5e-6 density: 2500 position { x: 6e-6 y: 6e-6 z: 6e-6 } velocity { x: 0.3 } }
  particle { radius: 2.5e-6 density: 2500 position { x: 11.2e-6 y: 6e-6 z: 6e-6 } }
}
time { steps: 60 }
output { field_interval: 30 particle_interval: 10 report_interval: 10 }
SCENE
python=/usr/bin/python3; [ -x "$python" ] || python=python3  # Debian's, with python3-zmq and python3-protobuf
for path in hub direct; do
  "$co" run "$py" --out "$out/python_$path" --coupling "$path" --timeout 30 --quiet \
    --dem-command "$python $here/examples/python_dem/dem_server.py --bind {endpoint} --proto-dir $build/python"
done
echo "reference runs in $out"
