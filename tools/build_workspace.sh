#!/usr/bin/env bash
# colcon build of the workspace, skipping packages whose sources are unchanged since
# their last successful build (a content hash per package in build/<pkg>/.source_hash).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="$PWD/.venv"
# CMake finds the wheels' packages via CMAKE_PREFIX_PATH; rosidl finds the registered type
# supports through the ament index, so AMENT_PREFIX_PATH must name the venv prefix too.
export PATH="$VENV/bin:$PATH" CMAKE_PREFIX_PATH="$VENV" AMENT_PREFIX_PATH="$VENV"
unset COLCON_PREFIX_PATH

source_hash() {
  (cd "src/$1" && find . -type f -not -path '*/__pycache__/*' -not -name '*.pyc' -print0 \
     | LC_ALL=C sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)
  sha256sum requirements/constraints.txt | cut -d' ' -f1
}

changed=()
for dir in src/*/; do
  pkg="$(basename "$dir")"
  [ -f "src/$pkg/package.xml" ] || continue
  if [ "$(source_hash "$pkg")" != "$(cat "build/$pkg/.source_hash" 2>/dev/null || true)" ] \
      || [ ! -d "install/$pkg" ]; then
    changed+=("$pkg")
  fi
done

warm_kernels() {
  # shellcheck disable=SC1091
  (set +u; source tools/env.sh && python -m hybrid_mt_ga.warm_kernels)
}

if [ ${#changed[@]} -eq 0 ]; then
  echo "build: all packages up to date"
  [ -d build/numba-cache ] || warm_kernels
  exit 0
fi

echo "build: colcon build ${changed[*]}"
colcon --log-base log build --symlink-install --event-handlers console_direct- \
  --packages-select "${changed[@]}" \
  --cmake-args -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF
# numba keys its cache on each kernel's own file only: start afresh after any change.
rm -rf build/numba-cache
warm_kernels
for pkg in "${changed[@]}"; do
  source_hash "$pkg" > "build/$pkg/.source_hash"
done
