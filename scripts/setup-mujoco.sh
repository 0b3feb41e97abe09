#!/usr/bin/env bash
# Fetch the MuJoCo shared library that belt-playground links against.
#
# mujoco-rs =7.0.0 mirrors the struct layouts of MuJoCo 3.17.0 exactly, so we take the
# `libmujoco.so.3.17.0` that the official PyPI wheel `mujoco==3.17.0` ships (needs glibc >= 2.28)
# and place it in third_party/mujoco/lib/ (git-ignored). .cargo/config.toml points
# BELT_MUJOCO_LIB_DIR there (and MUJOCO_DYNAMIC_LINK_DIR at the linker-script forwarder in
# crates/playground/link), and the build bakes an rpath into every binary, so nothing needs
# LD_LIBRARY_PATH afterwards.
#
# Idempotent: does nothing when the library is already in place. Only needs PyPI.
set -euo pipefail

MUJOCO_VERSION="3.17.0"
LIB_NAME="libmujoco.so.${MUJOCO_VERSION}"

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
lib_dir="${repo_root}/third_party/mujoco/lib"

link_names() {
  # libmujoco.so for the linker (-lmujoco); the soname link in case the soname differs from
  # the file name (the wheel's soname is the full versioned name, but keep both robust).
  ln -sfn "${LIB_NAME}" "${lib_dir}/libmujoco.so"
  local soname=""
  if command -v objdump >/dev/null 2>&1; then
    soname="$(objdump -p "${lib_dir}/${LIB_NAME}" 2>/dev/null | awk '/SONAME/ {print $2}')"
  fi
  if [ -n "${soname}" ] && [ "${soname}" != "${LIB_NAME}" ]; then
    ln -sfn "${LIB_NAME}" "${lib_dir}/${soname}"
  fi
}

if [ -f "${lib_dir}/${LIB_NAME}" ]; then
  link_names
  echo "MuJoCo ${MUJOCO_VERSION} already present in ${lib_dir}"
  exit 0
fi

pip_cmd=()
if command -v python3 >/dev/null 2>&1 && python3 -m pip --version >/dev/null 2>&1; then
  pip_cmd=(python3 -m pip)
elif command -v pip3 >/dev/null 2>&1; then
  pip_cmd=(pip3)
elif command -v pip >/dev/null 2>&1; then
  pip_cmd=(pip)
else
  cat >&2 <<MSG
error: pip is needed to download the MuJoCo ${MUJOCO_VERSION} wheel from PyPI, but neither
'python3 -m pip', 'pip3' nor 'pip' was found.
Install it (e.g. 'sudo apt-get install python3-pip', or 'python3 -m ensurepip --user'),
then rerun: bash scripts/setup-mujoco.sh   (or: make setup)
MSG
  exit 1
fi

extract_py=""
if command -v python3 >/dev/null 2>&1; then
  extract_py=python3
elif command -v python >/dev/null 2>&1; then
  extract_py=python
fi
if [ -z "${extract_py}" ] && ! command -v unzip >/dev/null 2>&1; then
  echo "error: need python3 or unzip to unpack the MuJoCo wheel" >&2
  exit 1
fi

tmp="$(mktemp -d)"
trap 'rm -rf "${tmp}"' EXIT

echo "Downloading the mujoco==${MUJOCO_VERSION} wheel from PyPI ..."
# The wheel is a CPython-version-tagged manylinux build, but the C library inside is the same
# for every Python tag; pin tag and platform so this works whatever the local Python is.
if ! "${pip_cmd[@]}" download "mujoco==${MUJOCO_VERSION}" --no-deps --only-binary=:all: \
  --python-version 3.12 --implementation cp --abi cp312 \
  --platform manylinux_2_28_x86_64 -d "${tmp}" --quiet; then
  echo "error: 'pip download mujoco==${MUJOCO_VERSION}' failed (is PyPI reachable?)" >&2
  exit 1
fi

wheel="$(ls "${tmp}"/mujoco-"${MUJOCO_VERSION}"-*.whl 2>/dev/null | head -n 1)"
if [ -z "${wheel}" ]; then
  echo "error: no mujoco ${MUJOCO_VERSION} wheel found after download in ${tmp}" >&2
  exit 1
fi

mkdir -p "${lib_dir}"
member="mujoco/${LIB_NAME}"
if [ -n "${extract_py}" ]; then
  "${extract_py}" - "${wheel}" "${member}" "${lib_dir}/${LIB_NAME}.part" <<'PY'
import shutil, sys, zipfile
wheel, member, dest = sys.argv[1:4]
with zipfile.ZipFile(wheel) as zf:
    try:
        src = zf.open(member)
    except KeyError:
        sys.exit(f"error: {member} is not in {wheel}")
    with src, open(dest, "wb") as out:
        shutil.copyfileobj(src, out)
PY
else
  unzip -p "${wheel}" "${member}" > "${lib_dir}/${LIB_NAME}.part"
fi
chmod 0755 "${lib_dir}/${LIB_NAME}.part"
mv "${lib_dir}/${LIB_NAME}.part" "${lib_dir}/${LIB_NAME}"
link_names
echo "Installed ${lib_dir}/${LIB_NAME}"
