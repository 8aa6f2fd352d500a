#!/usr/bin/env bash
# Installs what the suite needs on Debian 12, only where it is missing:
# YADE, LAMMPS (GRANULAR package), voro++ (radical Voronoi cells, analysis/voronoi.py) and
# Debian's numpy, scipy, matplotlib, pytest, and pytest-xdist (make test runs on two workers).
set -euo pipefail
PACKAGES="yade lammps voro++ python3-numpy python3-scipy python3-matplotlib python3-pytest python3-pytest-xdist"
missing=""
for p in $PACKAGES; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
  echo "setup: installing$missing"
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q $missing
fi
/usr/bin/python3 -c "import numpy, scipy, matplotlib, pytest, xdist" || { echo "setup: Debian's python3 cannot import numpy/scipy/matplotlib/pytest/xdist" >&2; exit 1; }
command -v yade >/dev/null || { echo "setup: yade not on PATH" >&2; exit 1; }
command -v lmp >/dev/null || { echo "setup: lmp (LAMMPS) not on PATH" >&2; exit 1; }
command -v voro++ >/dev/null || { echo "setup: voro++ not on PATH" >&2; exit 1; }
