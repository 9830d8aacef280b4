#!/usr/bin/env bash
# Installs the real consumers the import tests drive (tests/test_consumers_*.py):
#   * Blender as a Python module (`bpy` from PyPI) in its own venv, because bpy pins its own
#     Python and numpy versions that differ from the project's;
#   * Debian's `chromium` for the three.js viewer test (driven by playwright-core from npm);
#   * Debian's `godot3-server` (Godot 3.2.3, headless) for the Godot import test.
# Idempotent and cached under ~/.cache/wakeup/consumers/: a rerun on the same machine only
# checks the stamp files and the installed packages. The gltf-validator comes from npm (`npm ci`), not from here.
set -euo pipefail

CACHE="${WAKEUP_CONSUMERS_DIR:-$HOME/.cache/wakeup/consumers}"
BPY_VERSION="${WAKEUP_BPY_VERSION:-5.3.0}"
BPY_PYTHON="${WAKEUP_BPY_PYTHON:-}"
VENV="$CACHE/bpy-$BPY_VERSION"
STAMP="$VENV/.wakeup-ok"
mkdir -p "$CACHE"

APT_UPDATED=0
apt_install() {  # Debian packages, with one `apt-get update` per run
  export DEBIAN_FRONTEND=noninteractive
  if [ "$APT_UPDATED" = 0 ]; then apt-get update -qq; APT_UPDATED=1; fi
  apt-get install -y -qq "$@" >/dev/null
}

# --- Blender as a module -----------------------------------------------------------------
if [ -f "$STAMP" ] && "$VENV/bin/python" -c "import bpy" >/dev/null 2>&1; then
  echo "setup_consumers: bpy $BPY_VERSION ready in $VENV (cached)"
else
  if [ -z "$BPY_PYTHON" ]; then
    # bpy 5.1+ wheels are built for CPython 3.13 only (5.0.x: 3.11).
    for cand in "$HOME/.pyenv/versions/3.13.0/bin/python3" \
                $(ls -d "$HOME"/.pyenv/versions/3.13.*/bin/python3 2>/dev/null) \
                "$(command -v python3.13 || true)"; do
      if [ -n "$cand" ] && [ -x "$cand" ]; then BPY_PYTHON="$cand"; break; fi
    done
  fi
  if [ -z "$BPY_PYTHON" ]; then
    echo "setup_consumers: no Python 3.13 found for bpy $BPY_VERSION;" \
         "set WAKEUP_BPY_PYTHON to a CPython 3.13 interpreter" >&2
    exit 1
  fi
  echo "setup_consumers: creating bpy $BPY_VERSION venv with $BPY_PYTHON"
  rm -rf "$VENV"
  "$BPY_PYTHON" -m venv "$VENV"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check "bpy==$BPY_VERSION"
  "$VENV/bin/python" -c "import bpy; print('setup_consumers: bpy', bpy.app.version_string)"
  touch "$STAMP"
fi
# The tests find the interpreter through this link.
ln -sfn "$VENV" "$CACHE/bpy"

# --- Chromium ----------------------------------------------------------------------------
if [ -x /usr/bin/chromium ]; then
  echo "setup_consumers: chromium present"
else
  echo "setup_consumers: installing Debian chromium"
  apt_install chromium
fi
/usr/bin/chromium --version 2>/dev/null

# --- Godot 3 (headless server build) -----------------------------------------------------
if command -v godot3-server >/dev/null 2>&1; then
  echo "setup_consumers: godot3-server present"
else
  echo "setup_consumers: installing Debian godot3-server"
  apt_install godot3-server
fi
echo "setup_consumers: godot3-server $(godot3-server --version 2>/dev/null | tail -n 1)"
