#!/usr/bin/env bash
# Install the heavy stack flypipe links against, into a project-local venv (.venv/):
#   - libtorch 2.13.0 (from the PyPI torch wheel) for tch 0.26.0
#   - MuJoCo 3.17.0 (from the PyPI mujoco wheel) for mujoco-rs 7.0.0+mj-3.17.0
#   - flygym 1.2.1 data files (NeuroMechFly MJCF, meshes, behaviour recordings)
#   - numpy / pyarrow / pandas / safetensors, to read our outputs from Python
# and write the environment facts to .flypipe/env.json and .flypipe/paths.json.
#
# Idempotent: a stamp file in the venv holds a hash of the pinned requirement lists; when it
# matches, pip is not run at all and the script prints one "setup: up to date" line.
#
# FLYPIPE_TORCH=cpu (default): CPU-minimal torch (torch without its Python deps, plus the two
#   small CUDA runtime wheels libtorch_cpu.so needs at load time). `import torch` does not work.
# FLYPIPE_TORCH=cuda: the full `pip install torch==2.13.0` (CUDA 13 runtime wheels, ~2.7 GB;
#   CUDA 13 needs an NVIDIA driver >= 580).
# Switching the variant recreates the venv; unset, the installed variant stays.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
FACTS_DIR="$ROOT/.flypipe"
STAMP="$VENV/flypipe-setup.stamp"
VARIANT_FILE="$VENV/flypipe-torch-variant"
PY_SERIES="3.11"
MUJOCO_VERSION="3.17.0"

log() { echo "setup: $*" >&2; }
die() { echo "setup: error: $*" >&2; exit 1; }

# Unset: keep the variant already installed (cpu on a fresh machine), so that a plain
# ./flypipe after FLYPIPE_TORCH=cuda setup does not switch the venv back.
INSTALLED=""
[[ -f "$VARIANT_FILE" ]] && INSTALLED="$(cat "$VARIANT_FILE")"
VARIANT="${FLYPIPE_TORCH:-${INSTALLED:-cpu}}"
case "$VARIANT" in
  cpu|cuda) ;;
  *) die "FLYPIPE_TORCH must be 'cpu' or 'cuda', not '$VARIANT'" ;;
esac

# ---- pinned requirement lists -------------------------------------------------------------
# Installed with dependency resolution; every transitive dependency is pinned too (resolved with
# `pip install --dry-run --report` on Python 3.11, x86_64 Linux), so pip downloads nothing else.
REQ_RESOLVED=(
  "mujoco==${MUJOCO_VERSION}"
  "absl-py==2.5.1"
  "etils==1.15.0"
  "fsspec==2026.9.0"
  "glfw==2.11.0"
  "PyOpenGL==3.1.10"
  "typing_extensions==4.16.0"
  "zipp==4.1.2"
  "numpy==2.4.6"
  "pyarrow==26.0.1"
  "pandas==3.1.2"
  "python-dateutil==4.0.0"
  "tzdata==2026.6"
  "websockets==17.4"
  "safetensors==0.8.0"
)
# Installed with --no-deps.
REQ_NODEPS=(
  "flygym==1.2.1"
)
if [[ "$VARIANT" == cpu ]]; then
  REQ_TORCH_NODEPS=("torch==2.13.0" "nvidia-cuda-runtime==13.0.96" "nvidia-cuda-cupti==13.0.85")
  REQ_TORCH_DEPS=()
else
  REQ_TORCH_NODEPS=()
  REQ_TORCH_DEPS=("torch==2.13.0")
fi

spec_text() {
  echo "flypipe-setup v1"
  echo "python ${PY_SERIES}"
  echo "torch-variant ${VARIANT}"
  printf 'resolved %s\n' "${REQ_RESOLVED[@]}"
  printf 'nodeps %s\n' "${REQ_NODEPS[@]}"
  [[ ${#REQ_TORCH_NODEPS[@]} -eq 0 ]] || printf 'torch-nodeps %s\n' "${REQ_TORCH_NODEPS[@]}"
  [[ ${#REQ_TORCH_DEPS[@]} -eq 0 ]] || printf 'torch-deps %s\n' "${REQ_TORCH_DEPS[@]}"
}
SPEC_HASH="$(spec_text | sha256sum | cut -d' ' -f1)"

did_something=0

# ---- the venv --------------------------------------------------------------------------------
pick_python() {
  local cand
  for cand in "python${PY_SERIES}" python3; do
    if command -v "$cand" >/dev/null 2>&1 &&
       [[ "$("$cand" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)" == "$PY_SERIES" ]]; then
      echo "$cand"
      return 0
    fi
  done
  return 1
}

if [[ -d "$VENV" && -f "$VARIANT_FILE" && "$(cat "$VARIANT_FILE")" != "$VARIANT" ]]; then
  log "torch variant changes from $(cat "$VARIANT_FILE") to $VARIANT: recreating .venv"
  rm -rf "$VENV"
fi
if [[ ! -x "$VENV/bin/python" ]] ||
   [[ "$("$VENV/bin/python" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null || true)" != "$PY_SERIES" ]]; then
  PYTHON_BOOT="$(pick_python)" || die "need Python ${PY_SERIES} (python${PY_SERIES} or python3)"
  log "creating .venv with $PYTHON_BOOT"
  rm -rf "$VENV"
  "$PYTHON_BOOT" -m venv "$VENV"
  did_something=1
fi
PY="$VENV/bin/python"

# ---- packages --------------------------------------------------------------------------------
if [[ ! -f "$STAMP" || "$(cat "$STAMP")" != "$SPEC_HASH" ]]; then
  rm -f "$STAMP"
  echo "$VARIANT" >"$VARIANT_FILE"
  pip_install() { "$PY" -m pip install --disable-pip-version-check --no-input -q "$@" >&2; }
  log "pip: ${REQ_RESOLVED[*]}"
  pip_install "${REQ_RESOLVED[@]}"
  log "pip --no-deps: ${REQ_NODEPS[*]}"
  pip_install --no-deps "${REQ_NODEPS[@]}"
  if [[ ${#REQ_TORCH_NODEPS[@]} -gt 0 ]]; then
    log "pip --no-deps (torch, CPU-minimal; ~1.2 GB the first time): ${REQ_TORCH_NODEPS[*]}"
    pip_install --no-deps "${REQ_TORCH_NODEPS[@]}"
  fi
  if [[ ${#REQ_TORCH_DEPS[@]} -gt 0 ]]; then
    log "pip (torch with CUDA; ~2.7 GB the first time): ${REQ_TORCH_DEPS[*]}"
    pip_install "${REQ_TORCH_DEPS[@]}"
  fi
  echo "$SPEC_HASH" >"$STAMP.tmp"
  mv -f "$STAMP.tmp" "$STAMP"
  did_something=1
fi

# ---- system packages (Debian) ----------------------------------------------------------------
# Not linked by any stage build; needed at run time by the report's browser test (chromium,
# headless) and by offscreen MuJoCo rendering (EGL with Mesa's software renderer). Installed with
# apt-get when missing and this runs as root; otherwise the missing ones are named.
SYSTEM_PACKAGES=(chromium libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1)
missing_pkgs=()
for pkg in "${SYSTEM_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing_pkgs+=("$pkg")
done
if [[ ${#missing_pkgs[@]} -gt 0 ]]; then
  if [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null 2>&1; then
    log "apt-get install ${missing_pkgs[*]} (the report's browser test, offscreen rendering)"
    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing_pkgs[@]}"; } >&2 ||
      die "apt-get install ${missing_pkgs[*]} failed"
    did_something=1
  else
    log "warning: missing Debian packages ${missing_pkgs[*]}: install them (the report's browser test needs chromium; FLYPIPE_SKIP_BROWSER=1 skips that test)"
  fi
fi

# ---- facts -----------------------------------------------------------------------------------
# The package facts come from the installed distributions' metadata; torch is never imported
# (that fails in the CPU-minimal install, which lacks torch's Python dependencies).
RUSTC_VERSION="$(rustc --version 2>/dev/null | awk '{print $2}')" || true
[[ -n "$RUSTC_VERSION" ]] || die "rustc not found"
PLATFORM="$(uname -m)-$(uname -s | tr '[:upper:]' '[:lower:]')"
mkdir -p "$FACTS_DIR"

out="$(
  FLYPIPE_ROOT="$ROOT" FLYPIPE_VARIANT="$VARIANT" FLYPIPE_RUSTC="$RUSTC_VERSION" \
  FLYPIPE_PLATFORM="$PLATFORM" FLYPIPE_MUJOCO="$MUJOCO_VERSION" "$PY" - <<'EOF'
import json, os, platform, sys
from importlib import metadata

root = os.environ["FLYPIPE_ROOT"]
venv = os.path.join(root, ".venv")
facts_dir = os.path.join(root, ".flypipe")
changed = []

def dist(name):
    try:
        return metadata.distribution(name)
    except metadata.PackageNotFoundError:
        sys.exit(f"setup: error: package {name} is not installed in .venv")

torch, mujoco, flygym = dist("torch"), dist("mujoco"), dist("flygym")
torch_dir = os.path.abspath(str(torch.locate_file("torch")))
mujoco_pkg = os.path.abspath(str(mujoco.locate_file("mujoco")))
flygym_data = os.path.abspath(str(flygym.locate_file("flygym/data")))
if mujoco.version != os.environ["FLYPIPE_MUJOCO"]:
    sys.exit(f"setup: error: mujoco {mujoco.version} installed, expected {os.environ['FLYPIPE_MUJOCO']}")

# The lib/ folder mujoco-rs wants (MUJOCO_DYNAMIC_LINK_DIR): the wheel ships only the versioned file.
so_name = f"libmujoco.so.{mujoco.version}"
so_path = os.path.join(mujoco_pkg, so_name)
if not os.path.isfile(so_path):
    sys.exit(f"setup: error: {so_path} missing from the mujoco wheel")
lib_dir = os.path.join(venv, "mujoco-lib")
os.makedirs(lib_dir, exist_ok=True)
for link in ("libmujoco.so", so_name):
    p = os.path.join(lib_dir, link)
    if os.path.islink(p) and os.readlink(p) == so_path:
        continue
    tmp = p + ".tmp"
    if os.path.lexists(tmp):
        os.remove(tmp)
    os.symlink(so_path, tmp)
    os.replace(tmp, p)
    changed.append(f".venv/mujoco-lib/{link}")

def cpu_isa():
    # The clone of flypipe-nn's CSR kernels (target_clones avx512f / fma / default in
    # crates/nn/csrc) this CPU runs: results differ in their last bits between clones, so the
    # stages that run them (il, ppo) name this fact in their `env:` list.
    flags = set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    flags.update(line.split(":", 1)[1].split())
                    break
    except OSError:
        pass
    return "avx512f" if "avx512f" in flags else "fma" if "fma" in flags else "default"

env = {
    "cpu_isa": cpu_isa(),
    "libtorch": torch.version,
    "torch_variant": os.environ["FLYPIPE_VARIANT"],
    "mujoco": mujoco.version,
    "flygym": flygym.version,
    "rustc": os.environ["FLYPIPE_RUSTC"],
    "python": platform.python_version(),
    "platform": os.environ["FLYPIPE_PLATFORM"],
}
paths = {
    "libtorch_dir": torch_dir,
    "mujoco_lib_dir": lib_dir,
    "flygym_data_dir": flygym_data,
    "python": os.path.join(venv, "bin", "python"),
}
for d, name in ((torch_dir, "libtorch_dir"), (flygym_data, "flygym_data_dir")):
    if not os.path.isdir(d):
        sys.exit(f"setup: error: {name} {d} does not exist")

def write_json(name, obj):
    path = os.path.join(facts_dir, name)
    text = json.dumps(obj, indent=2, sort_keys=False) + "\n"
    try:
        with open(path) as f:
            if f.read() == text:
                return
    except FileNotFoundError:
        pass
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    changed.append(f".flypipe/{name}")

write_json("env.json", env)
write_json("paths.json", paths)
print(" ".join(changed))
EOF
)"

if [[ -n "$out" ]]; then
  log "wrote $out"
  did_something=1
fi
if [[ "$did_something" == 0 ]]; then
  log "up to date"
fi
