# One render job's workers as a Kubernetes Job: N pods join the coordinator,
# render until the job is done, and exit 0. The coordinator runs elsewhere:
#   coordinator render scene.gltf --listen 0.0.0.0:7000 --local-workers 0 --token-file token
# Create the token secret first:
#   kubectl create secret generic entropy-tree-token --from-literal=token=...
# Untested here (no cluster); kept minimal on purpose.
apiVersion: batch/v1
kind: Job
metadata:
  name: entropy-tree-workers
spec:
  parallelism: 16
  completions: 16
  backoffLimit: 4
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: worker
          image: entropy-tree-worker:latest
          args: ["--coordinator", "http://coordinator.example:7000"]
          env:
            - name: ENTROPY_TREE_TOKEN
              valueFrom: { secretKeyRef: { name: entropy-tree-token, key: token } }
          resources:
            requests: { cpu: "4" }
