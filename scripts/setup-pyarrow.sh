#!/usr/bin/env bash
# Install pyarrow, a Parquet reader that is not ours, into third_party/python (git-ignored),
# for `make test`'s cross-check of the play data (crates/learn/tests/data_io.rs) and for
# scripts/check-parquet.py (`make setup-test`, which `make test` runs). No virtual environment
# and no system or user site-packages are touched (pip's download cache aside); the test and the
# script put third_party/python on their path.
#
# Idempotent: does nothing when this version already imports with this python3 (pyarrow is
# compiled for one Python version: after a python3 upgrade it is installed again). Only needs
# PyPI. pyarrow 18.1.0 has wheels for CPython 3.9 to 3.13.
set -euo pipefail

PYARROW_VERSION="18.1.0"
repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dest="${repo_root}/third_party/python"
stamp="${dest}/.pyarrow-${PYARROW_VERSION}"

if [ -f "${stamp}" ] && PYTHONPATH="${dest}" python3 -c "import pyarrow.parquet" 2>/dev/null; then
  echo "pyarrow ${PYARROW_VERSION} already present in ${dest}"
  exit 0
fi
if ! command -v python3 >/dev/null 2>&1 || ! python3 -m pip --version >/dev/null 2>&1; then
  cat >&2 <<MSG
error: 'python3 -m pip' is needed to install pyarrow ${PYARROW_VERSION} from PyPI (the test suite
reads the play data with it). Install it (e.g. 'sudo apt-get install python3-pip'), then rerun:
bash scripts/setup-pyarrow.sh   (or: make setup-test)
MSG
  exit 1
fi

echo "Installing pyarrow==${PYARROW_VERSION} from PyPI into ${dest} ..."
part="${dest}.part"
rm -rf "${part}"
# The wheel is built for this python3 (the one the test and the script run).
if ! PIP_ROOT_USER_ACTION=ignore python3 -m pip install --quiet --disable-pip-version-check --no-deps --only-binary=:all: \
  --target "${part}" "pyarrow==${PYARROW_VERSION}"; then
  rm -rf "${part}"
  echo "error: 'pip install pyarrow==${PYARROW_VERSION}' failed (is PyPI reachable? its wheels cover CPython 3.9 to 3.13; this is $(python3 --version))" >&2
  exit 1
fi
PYTHONPATH="${part}" python3 -c "import pyarrow.parquet" || {
  rm -rf "${part}"
  echo "error: pyarrow ${PYARROW_VERSION} installed but does not import with $(python3 --version)" >&2
  exit 1
}
touch "${part}/.pyarrow-${PYARROW_VERSION}"
rm -rf "${dest}"
mv "${part}" "${dest}"
echo "Installed pyarrow ${PYARROW_VERSION} in ${dest}"
