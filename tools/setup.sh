#!/usr/bin/env bash
# Prepare everything the project needs, idempotently:
#   1. Debian's libclang-dev (bindgen in the `fmi` importer crate used by the Rust tests needs
#      it) and binutils (`nm`, used by the pytest suite), if missing,
#   2. the project-local Python virtualenv .venv with tools/requirements.txt (the exact pins) and
#      the project's Python package em_mes (tools/pyproject.toml) installed editable into it,
#   3. the FMU binaries, packaged into dist/*.fmu by tools/fmu-pack.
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

# --- 2. Python virtualenv ----------------------------------------------------------------
VENV="$ROOT/.venv"
REQ="$ROOT/tools/requirements.txt"
STAMP="$VENV/.requirements.sha256"
want="$(cat "$REQ" "$ROOT/tools/pyproject.toml" | sha256sum | cut -d' ' -f1)"
if [ -x "$VENV/bin/python" ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ]; then
    say "virtualenv .venv is up to date with tools/requirements.txt"
else
    if [ ! -x "$VENV/bin/python" ]; then
        say "creating virtualenv .venv ($(python3 --version))"
        python3 -m venv "$VENV"
    fi
    say "installing tools/requirements.txt and the em_mes package (editable) into .venv"
    "$VENV/bin/python" -m pip install --disable-pip-version-check -q -r "$REQ"
    "$VENV/bin/python" -m pip install --disable-pip-version-check -q --no-deps -e "$ROOT/tools"
    echo "$want" > "$STAMP"
fi

# --- 3. FMUs -----------------------------------------------------------------------------
say "building and packaging the FMUs (cargo run --release -p tools --bin fmu-pack -- build)"
cargo run --release -q -p tools --bin fmu-pack -- build
say "setup done"
