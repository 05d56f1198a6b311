#!/usr/bin/env bash
# Set up a fresh Debian 12 machine for avatar: Debian libraries, a venv, the package.
#   scripts/setup.sh run    what `make run` needs (EGL/Mesa for the renderer)
#   scripts/setup.sh test   also what the tests need (ImageMagick, tmux, Blender; Xvfb, xterm, xwd, kitty;
#                           Chromium; python3-numpy for Blender's glTF importer; Node and the glTF-Validator)
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:-run}
VENV=${VENV:-.venv}
PYTHON=${PYTHON:-python3}

# step WHAT CMD...: say what is being done, run CMD with its output in $log, and say so
# again every 15 s while it runs; on failure show the log and stop.
step() {
  local what=$1 t=0 pid
  shift
  echo "setup:   $what"
  "$@" >>"$log" 2>&1 &
  pid=$!
  while kill -0 "$pid" 2>/dev/null; do
    sleep 1
    t=$((t + 1))
    if ((t % 15 == 0)); then echo "setup:     ... ${t} s"; fi
  done
  if ! wait "$pid"; then
    cat "$log" >&2
    echo "setup: failed while $what (log: $log)" >&2
    exit 1
  fi
}

debs=(libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri libgles2 libgbm1)
[[ $mode == test ]] && debs+=(libosmesa6 imagemagick tmux blender xvfb xterm x11-apps kitty chromium)
[[ $mode == test ]] && debs+=(python3-numpy) # Blender's glTF importer needs it
# Node for the glTF-Validator: Debian's, unless a node with npm is there already
[[ $mode == test ]] && ! command -v npm >/dev/null && debs+=(nodejs npm)

missing=()
for d in "${debs[@]}"; do
  dpkg-query -W -f='${Status}' "$d" 2>/dev/null | grep -q "install ok installed" || missing+=("$d")
done
if ((${#missing[@]})); then
  if [[ $(id -u) == 0 ]]; then
    echo "setup: installing Debian packages: ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    log=$(mktemp -t avatar-apt.XXXXXX)
    step "reading the package lists (apt-get update)" apt-get update -qq
    step "installing ${#missing[@]} Debian package(s) (apt-get install; Blender takes a few minutes)" \
      apt-get install -y -qq --no-install-recommends "${missing[@]}"
    rm -f "$log"
  else
    echo "setup: missing Debian packages; run:  sudo apt-get install -y ${missing[*]}" >&2
  fi
fi

if [[ ! -x $VENV/bin/python ]]; then
  echo "setup: creating $VENV"
  "$PYTHON" -m venv "$VENV"
fi
stamp=$VENV/.avatar-installed-$mode
want=$(sha256sum pyproject.toml | cut -c1-16)
if [[ ! -f $stamp || $(cat "$stamp") != "$want" ]]; then
  echo "setup: installing avatar into $VENV"
  log=$VENV/pip-install.log
  : >"$log"
  if [[ $mode == test ]]; then extra="[test,bench]"; else extra=""; fi
  step "upgrading pip" "$VENV/bin/python" -m pip install -q --upgrade pip
  step "installing avatar and its dependencies (numpy, scipy, Textual, pyrender...; pip)" \
    "$VENV/bin/python" -m pip install -q -e ".$extra"
  echo "$want" > "$stamp"
  echo "setup: ready (pip's log: $log); the avatar command is $VENV/bin/avatar (or . $VENV/bin/activate first)"
fi

# the Node tools the tests run (tests/node/package.json, pinned by its package-lock.json):
# the Khronos glTF-Validator, into tests/node/node_modules (gitignored)
if [[ $mode == test ]]; then
  lock=tests/node/package-lock.json
  nstamp=tests/node/node_modules/.avatar-installed
  if ! command -v npm >/dev/null; then
    echo "setup: npm is missing (the glTF tests need it); run:  sudo apt-get install -y nodejs npm" >&2
  elif [[ ! -f $nstamp || $(cat "$nstamp") != $(sha256sum "$lock" | cut -c1-16) ]]; then
    log=$(mktemp -t avatar-npm.XXXXXX)
    step "installing the glTF-Validator (npm ci in tests/node)" npm ci --prefix tests/node --no-audit --no-fund
    sha256sum "$lock" | cut -c1-16 > "$nstamp"
    rm -f "$log"
  fi
fi
