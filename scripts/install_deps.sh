#!/usr/bin/env bash
# Installs trackbound's build and run dependencies from Debian 12 packages (run as root).
# Idempotent and quick when everything is already installed: apt-get runs only if something is missing.
set -euo pipefail

PACKAGES=(
  g++ cmake ninja-build git pkg-config          # toolchain
  libeigen3-dev                                 # linear algebra in the numeric core
  libsundials-dev                               # CVODE (BDF) and ARKODE (explicit RK) integrators
  libtbb-dev                                    # parallel study runner (oneTBB)
  libboost-dev librandom123-dev                 # Sobol points, quantiles, Clopper-Pearson; Philox streams
  libtomlplusplus-dev                           # study files
  libnlopt-dev libnlopt-cxx-dev                 # tuning and worst-case search
  libhdf5-dev                                   # results files
  libopenmpi-dev openmpi-bin                    # optional MPI distribution (mpirun -np N trackbound run)
  libcli11-dev nlohmann-json3-dev               # command line and JSON output
  catch2                                        # unit tests (Catch2 v2)
  clang libclang-rt-14-dev                      # libFuzzer target of the study-file parser
  python3 python3-numpy python3-h5py python3-matplotlib   # plots and end-to-end tests
  python3-pandas                                # the documented snippets and the export test (pandas.read_csv)
  chromium                                      # the report test renders each page in headless Chromium
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install_deps: all ${#PACKAGES[@]} packages present"
  exit 0
fi

echo "install_deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
