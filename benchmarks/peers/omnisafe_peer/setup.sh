#!/usr/bin/env bash
# Build OmniSafe 0.5.0 (the study's library) in its own venv, beside and never inside the project's.
# It installs on Python 3.10 with numpy < 2 (about 6 GB with its torch). srpl_sumo's own runtime
# dependencies are added without their resolver (OmniSafe pins gymnasium 0.28; srpl_sumo's env runs on it),
# and srpl_sumo itself is used from the checkout through PYTHONPATH.
#   usage: benchmarks/peers/omnisafe_peer/setup.sh [DIR]   (default .peers/omnisafe, git-ignored): a venv DIR/venv.
#   The scripts then find DIR/venv/bin/python when DIR is .peers/omnisafe; elsewhere set
#   SRPL_OMNISAFE_PYTHON=DIR/venv/bin/python or pass --omnisafe-python. Python 3.10: $PYTHON310 (default python3.10).
set -euo pipefail
VENV="${1:-.peers/omnisafe}/venv"
PY310="${PYTHON310:-python3.10}"
if [ ! -x "$VENV/bin/python" ]; then
    "$PY310" -m venv "$VENV"
fi
"$VENV/bin/pip" install "omnisafe==0.5.0" "numpy<2"
"$VENV/bin/pip" install "numpy<2" "scipy>=1.10" "shapely>=2.0" "rtree>=1.0" "psutil>=5.9" \
    "libsumo>=1.20" "eclipse-sumo>=1.20" "sumolib>=1.20"
"$VENV/bin/python" -c "import omnisafe, libsumo, gymnasium; print('omnisafe', omnisafe.__version__, 'gymnasium', gymnasium.__version__)"
echo "OmniSafe peer ready: $VENV"
