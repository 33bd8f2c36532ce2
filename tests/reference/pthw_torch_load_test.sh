#!/usr/bin/env bash
# Each golden agent of shared/reference/sad_agents imported, exported again, and loaded by
# PyTorch itself as the reference's utils.load_weight loads it (torch_load_check.py).
#
#   tests/reference/pthw_torch_load_test.sh IMPORT_REFERENCE EXPORT_REFERENCE AGENTS_DIR
set -euo pipefail
import=$1 export=$2 agents=$3
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
command -v /usr/bin/python3 >/dev/null && /usr/bin/python3 -c "import torch" 2>/dev/null || {
  echo "FAIL: Debian's python3-torch is missing (deploy/setup.sh installs it)" >&2
  exit 1
}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
pairs=()
for agent in paper_2p_init op_fc2_skip_init trained_128x1; do
  "$import" "$agents/$agent.pthw" "$tmp/$agent.pt" >/dev/null
  "$export" "$tmp/$agent.pt" "$tmp/$agent.pthw" >/dev/null
  pairs+=("$tmp/$agent.pthw" "$agents/$agent.pthw")
done
/usr/bin/python3 "$here/torch_load_check.py" "${pairs[@]}"
