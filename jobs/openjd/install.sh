#!/usr/bin/env bash
# Installs the Open Job Description CLI (openjd-cli, from PyPI) into a virtual environment, for running
# jobs/openjd/*.yaml on this machine and for tests/schedulers.rs.
#
#   jobs/openjd/install.sh [VENV]     (default: target/openjd-venv)
#
# Prints the line that points the tests at it: export RAYSTREAM_OPENJD=VENV/bin/openjd
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
venv=${1:-$root/target/openjd-venv}
if [ ! -x "$venv/bin/openjd" ]; then
  python3 -m venv "$venv" || {
    echo "install.sh: python3 -m venv failed; on Debian: apt-get install python3-venv" >&2
    exit 1
  }
  "$venv/bin/pip" install --quiet openjd-cli
fi
"$venv/bin/openjd" --version >&2
echo "export RAYSTREAM_OPENJD=$venv/bin/openjd"
