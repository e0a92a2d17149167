#!/usr/bin/env bash
# Sourced by scripts/furuta and scripts/test: makes .venv (CPython 3.11, the
# only Python the ROS 2 Jazzy wheels exist for) and installs the pinned
# requirements and the project's packages into it. Re-installs only when
# requirements.lock or a package's setup files change. Progress goes to stderr.
set -euo pipefail
FURUTA_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
FURUTA_VENV="$FURUTA_ROOT/.venv"

_furuta_python() {
  for candidate in "${FURUTA_PYTHON:-}" python3.11 python3; do
    [ -n "$candidate" ] || continue
    command -v "$candidate" >/dev/null 2>&1 || continue
    if "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
      echo "$candidate"; return 0
    fi
  done
  echo "error: CPython 3.11 not found (the ROS 2 Jazzy wheels need it); set FURUTA_PYTHON" >&2
  return 1
}

# The project's packages from an earlier install go first: a console script that
# moved to another package (furuta: furuta_bringup -> furuta_cli) is otherwise
# deleted by the old package's uninstall after the new one wrote it.
_furuta_uninstall_old() {
  local old
  old=$("$FURUTA_VENV/bin/python" -m pip list --disable-pip-version-check --format=freeze \
        | sed -n 's/^\(furuta[-_][a-z_-]*\)==.*/\1/p')
  [ -z "$old" ] || "$FURUTA_VENV/bin/python" -m pip uninstall -y $old
}

_furuta_bootstrap() {
  local stamp="$FURUTA_VENV/.furuta-installed" want
  want=$(cd "$FURUTA_ROOT" && cat requirements.lock web-assets.lock src/*/setup.py src/*/setup.cfg \
         | sha256sum)
  if [ -x "$FURUTA_VENV/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    return 0
  fi
  local py; py=$(_furuta_python)
  echo "furuta: setting up $FURUTA_VENV (once; about a minute)" >&2
  [ -x "$FURUTA_VENV/bin/python" ] || "$py" -m venv "$FURUTA_VENV" >&2
  local log="$FURUTA_VENV/install.log" args=()
  for pkg in "$FURUTA_ROOT"/src/*/; do args+=(-e "$pkg"); done
  if ! { "$FURUTA_VENV/bin/python" -m pip install --disable-pip-version-check \
           pip==26.3 setuptools==65.5.0 wheel==0.48.0 &&
         "$FURUTA_VENV/bin/python" -m pip install --disable-pip-version-check \
           -r "$FURUTA_ROOT/requirements.lock" &&
         _furuta_uninstall_old &&
         "$FURUTA_VENV/bin/python" -m pip install --disable-pip-version-check \
           --no-deps --no-build-isolation "${args[@]}" &&
         # the dashboard's browser files: pinned npm tarballs, sha512-checked
         "$FURUTA_VENV/bin/python" -m furuta_dashboard.assets install \
           --lock "$FURUTA_ROOT/web-assets.lock"; } >"$log" 2>&1; then
    tail -n 30 "$log" >&2
    echo "error: installing the environment failed; full log in $log" >&2
    return 1
  fi
  echo "$want" > "$stamp"
}

_furuta_bootstrap
