#!/usr/bin/env bash
# Validates the manifests against the Kubernetes API schema of several
# releases with the kubernetes-validate package (PyPI), in its own venv.
#   bash worker/deploy/k8s/validate.sh
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
venv=${VENV:-$HOME/.cache/k8s-validate-venv}
[ -x "$venv/bin/kubernetes-validate" ] || { python3 -m venv "$venv" && "$venv/bin/pip" install -q kubernetes-validate; }
# podFailurePolicy (job.yaml) needs 1.29 or later
for v in ${K8S_VERSIONS:-1.29.0 1.31.0 1.33.0 1.37.0}; do
  "$venv/bin/kubernetes-validate" --strict -k "$v" "$here"/job.yaml "$here"/deployment.yaml
done
echo "manifests valid"
