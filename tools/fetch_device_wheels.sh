#!/usr/bin/env bash
# Download, here, the wheels the GPU machine's image lacks (Python 3.12, x86-64) into .whl/ (git-ignored),
# for tools/device_train.sh: carry `.whl` in the device call. The versions are the ones this suite is tested with.
set -euo pipefail
cd "$(dirname "$0")/.."
PACKAGES=(pycocotools==2.0.11 albumentations==2.0.8 albucore==0.0.24 pydantic==2.13.4 pydantic-core==2.46.4
          annotated-types==0.7.0 typing-inspection==0.4.2 simsimd==6.5.16 stringzilla==5.3.2 jsonschema==4.26.0
          jsonschema-specifications==2025.9.1 referencing==0.37.0 rpds-py==0.30.0)
platforms=()
for n in 17 27 28 31 34 35; do platforms+=(--platform "manylinux_2_${n}_x86_64"); done
python3 -m pip download --quiet --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
    "${platforms[@]}" --platform manylinux2014_x86_64 --platform manylinux1_x86_64 -d .whl "${PACKAGES[@]}"
du -sh .whl && ls .whl
