# A long-lived worker pool: with --stay each pod waits (with backoff) for the
# next job after one is done. Same image, token Secret and thread rule as
# job.yaml. Liveness: the process exits on unrecoverable errors and the
# Deployment restarts it; no probe (a worker has no port).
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
      terminationGracePeriodSeconds: 10
      containers:
        - name: worker
          image: localhost/entropy-tree-worker:0.1
          imagePullPolicy: IfNotPresent
          args:
            - --coordinator=http://coordinator.example:7000
            - --token-file=/var/run/secrets/entropy-tree/token
            - --threads=$(CPU_LIMIT)
            - --name=$(POD_NAME)
            - --stay
          env:
            - name: CPU_LIMIT
              valueFrom: { resourceFieldRef: { resource: limits.cpu, divisor: "1" } }
            - name: POD_NAME
              valueFrom: { fieldRef: { fieldPath: metadata.name } }
          resources:
            requests: { cpu: "4", memory: 2Gi }
            limits: { cpu: "4", memory: 2Gi }
          volumeMounts:
            - { name: token, mountPath: /var/run/secrets/entropy-tree, readOnly: true }
            - { name: cache, mountPath: /tmp/cache }
      volumes:
        - name: token
          secret: { secretName: entropy-tree-token }
        - name: cache
          emptyDir: {}
