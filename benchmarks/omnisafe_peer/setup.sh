#!/usr/bin/env bash
# Build OmniSafe 0.5.0 (the study's library) in its own venv, beside and never inside the project's.
# It installs on Python 3.10 with numpy < 2 (about 6 GB with its torch). srpl_sumo's own runtime
# dependencies are added without their resolver (OmniSafe pins gymnasium 0.28; srpl_sumo's env runs on it),
# and srpl_sumo itself is used from the checkout through PYTHONPATH.
#   usage: benchmarks/omnisafe_peer/setup.sh [VENV_DIR]      (default /work/omnisafe_peer or $OMNISAFE_PEER)
set -euo pipefail
VENV="${1:-${OMNISAFE_PEER:-/work/omnisafe_peer}}"
PY310="${PYTHON310:-$HOME/.pyenv/versions/3.10.13/bin/python}"
if [ ! -x "$VENV/bin/python" ]; then
    "$PY310" -m venv "$VENV"
fi
"$VENV/bin/pip" install "omnisafe==0.5.0" "numpy<2"
"$VENV/bin/pip" install "numpy<2" "scipy>=1.10" "shapely>=2.0" "rtree>=1.0" "psutil>=5.9" \
    "libsumo>=1.20" "eclipse-sumo>=1.20" "sumolib>=1.20"
"$VENV/bin/python" -c "import omnisafe, libsumo, gymnasium; print('omnisafe', omnisafe.__version__, 'gymnasium', gymnasium.__version__)"
echo "OmniSafe peer ready: $VENV"
