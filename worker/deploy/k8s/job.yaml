# One render's workers as an Indexed Job: N pods join the coordinator,
# render until the job is done and exit 0 (3 if the coordinator is already
# gone, which counts as success: nothing was left to do). The coordinator
# runs elsewhere:
#   coordinator render scene.gltf --listen 0.0.0.0:7000 --local-workers 0 --token-file token
# First, the token as a Secret and the image on the nodes:
#   kubectl create secret generic entropy-tree-token --from-file=token=token
#   podman build -f worker/deploy/Dockerfile -t entropy-tree-worker:0.1 .   (or container/assemble.sh)
# Needs Kubernetes 1.29+ (podFailurePolicy without onPodConditions).
# Liveness: a worker has no port to probe; it exits on every failure it
# cannot recover from, and the Job's backoffLimit bounds the retries.
apiVersion: batch/v1
kind: Job
metadata:
  name: entropy-tree-workers
spec:
  completionMode: Indexed
  parallelism: 16
  completions: 16
  backoffLimit: 4
  podFailurePolicy:
    rules:
      - action: Ignore
        onExitCodes: { operator: In, values: [3] }
  template:
    spec:
      restartPolicy: Never
      # SIGTERM hands the leases back; give it time to reach the coordinator
      terminationGracePeriodSeconds: 10
      containers:
        - name: worker
          image: localhost/entropy-tree-worker:0.1
          imagePullPolicy: IfNotPresent
          # render threads = the CPU limit (whole CPUs; requests = limits)
          args:
            - --coordinator=http://coordinator.example:7000
            - --token-file=/var/run/secrets/entropy-tree/token
            - --threads=$(CPU_LIMIT)
            - --name=$(POD_NAME)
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
