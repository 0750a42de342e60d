# A long-lived worker pool: with --stay each pod waits (with backoff) for the
# next job after one is done. Untested here (no cluster).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: entropy-tree-pool
spec:
  replicas: 8
  selector: { matchLabels: { app: entropy-tree-worker } }
  template:
    metadata: { labels: { app: entropy-tree-worker } }
    spec:
      containers:
        - name: worker
          image: entropy-tree-worker:latest
          args: ["--coordinator", "http://coordinator.example:7000", "--stay"]
          env:
            - name: ENTROPY_TREE_TOKEN
              valueFrom: { secretKeyRef: { name: entropy-tree-token, key: token } }
