#!/usr/bin/env bash
# Prepare everything the project needs, idempotently:
#   1. Debian's libclang-dev (bindgen in the `fmi` importer crate used by the Rust tests needs
#      it) and binutils (`nm`, used by the pytest suite), if missing,
#   2. the project-local Python virtualenv .venv with tools/requirements.txt (the exact pins) and
#      the project's Python package em_mes (tools/pyproject.toml) installed editable into it,
#   3. the workspace built in release and the FMU binaries packaged into dist/*.fmu by
#      tools/fmu-pack (at the same time as 2).
# Safe to run again: each step is skipped or cheap when already done.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

say() { printf '==> [%4ds] %s\n' "$SECONDS" "$*"; }

# rustup installs cargo in ~/.cargo/bin, which a non-login shell may not have on PATH.
if ! command -v cargo >/dev/null 2>&1 && [ -x "${CARGO_HOME:-$HOME/.cargo}/bin/cargo" ]; then
    export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
fi

# --- 1. system packages ------------------------------------------------------------------
# libclang-dev: bindgen in the `fmi` importer crate (Rust C-ABI tests); binutils: `nm` (pytest).
missing=()
for pkg in libclang-dev binutils; do
    if dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q 'install ok installed'; then
        say "$pkg is installed"
    else
        missing+=("$pkg")
    fi
done
if [ "${#missing[@]}" -gt 0 ]; then
    SUDO=""
    if [ "$(id -u)" -ne 0 ]; then
        if command -v sudo >/dev/null 2>&1; then SUDO="sudo"; else
            echo "setup.sh: ${missing[*]} missing, and we are neither root nor have sudo" >&2
            exit 1
        fi
    fi
    say "installing ${missing[*]} (apt-get update first)"
    $SUDO apt-get update -q
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# --- 2. Python virtualenv and 3. FMUs, side by side ----------------------------------------
# pip mostly waits on the network and the disk, cargo on the CPU: they run at the same time.
VENV="$ROOT/.venv"
REQ="$ROOT/tools/requirements.txt"
STAMP="$VENV/.requirements.sha256"
want="$(cat "$REQ" "$ROOT/tools/pyproject.toml" | sha256sum | cut -d' ' -f1)"
venv_log="$(mktemp)"
trap 'rm -f "$venv_log"' EXIT
setup_venv() {
    if [ ! -x "$VENV/bin/python" ]; then
        python3 -m venv "$VENV"
    fi
    "$VENV/bin/python" -m pip install --disable-pip-version-check -q --no-compile -r "$REQ"
    "$VENV/bin/python" -m pip install --disable-pip-version-check -q --no-deps -e "$ROOT/tools"
    echo "$want" > "$STAMP"
}
venv_pid=""
if [ -x "$VENV/bin/python" ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ]; then
    say "virtualenv .venv is up to date with tools/requirements.txt"
else
    say "installing tools/requirements.txt and the em_mes package (editable) into .venv ($(python3 --version)), in the background"
    setup_venv > "$venv_log" 2>&1 &
    venv_pid=$!
fi

# The whole workspace in one build (the FMUs, fmu-pack, native-master, reference): one feature
# resolution for every crate, so that nothing is compiled twice (see fmu-pack's build).
say "building the workspace (cargo build --release --workspace) and packaging the FMUs (fmu-pack build)"
cargo_rc=0
cargo build --release -q --workspace || cargo_rc=$?
if [ "$cargo_rc" -eq 0 ]; then
    "${CARGO_TARGET_DIR:-$ROOT/target}/release/fmu-pack" build || cargo_rc=$?
fi

venv_rc=0
if [ -n "$venv_pid" ]; then
    wait "$venv_pid" || venv_rc=$?
    cat "$venv_log"
    if [ "$venv_rc" -ne 0 ]; then
        echo "setup.sh: installing the virtualenv .venv failed (exit $venv_rc)" >&2
    else
        say "virtualenv .venv installed"
    fi
fi
if [ "$cargo_rc" -ne 0 ]; then
    echo "setup.sh: building the FMUs failed (exit $cargo_rc)" >&2
fi
[ "$cargo_rc" -eq 0 ] && [ "$venv_rc" -eq 0 ] || exit 1
say "setup done"
