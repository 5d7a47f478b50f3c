# KubeRay RayJob: a Ray cluster on Kubernetes that runs one mbtrpo sweep, results on object
# storage, and is deleted when the sweep ends. Needs the KubeRay operator (>= 1.5 for
# authOptions) and an image with the project installed (deploy/Dockerfile):
#   docker build -f deploy/Dockerfile -t REGISTRY/mbtrpo:0.1.0 . && docker push REGISTRY/mbtrpo:0.1.0
#   kubectl create secret generic mbtrpo-s3 --from-literal=AWS_ACCESS_KEY_ID=... \
#       --from-literal=AWS_SECRET_ACCESS_KEY=... [--from-literal=AWS_ENDPOINT_URL=https://...]
#   kubectl apply -f deploy/rayjob.yaml
#   kubectl logs -f -l job-name=mbtrpo-sweep      # the sweep's progress lines and summary
#   mbtrpo summary s3://BUCKET/mbtrpo/paper       # from anywhere with the same credentials
# Replace REGISTRY and BUCKET. Every pod gets the S3 credentials (and endpoint, for S3-compatible
# stores) from the secret, as environment variables: never from the sweep file or the store.
# A sweep run again with the same --out and --resume runs only what is not there yet.
# Security: token authentication (authOptions) on every Ray API, the dashboard's job API included.
# The head's dashboard port (8265) stays open on the pod network because KubeRay's submitter pod
# submits the entrypoint through it (the head Service KubeRay creates, ClusterIP: reachable
# inside the cluster only); binding it to 127.0.0.1 would leave the submitter nothing to reach.
# Do not expose that Service outside the cluster (no LoadBalancer / Ingress) without the token.
# Checked offline by tests/test_deploy.py (its structure and the command); not run on Kubernetes.
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: mbtrpo-sweep
spec:
  entrypoint: >-
    python -m mbtrpo sweep /home/ray/mbtrpo/sweeps/paper.yaml
    --out s3://BUCKET/mbtrpo/paper --resume
  shutdownAfterJobFinishes: true
  ttlSecondsAfterFinished: 600
  backoffLimit: 0
  rayClusterSpec:
    rayVersion: "2.61.0"
    authOptions:
      mode: token
    headGroupSpec:
      rayStartParams:
        num-cpus: "0"   # the head schedules no trials: the workers hold every CPU
      template:
        spec:
          containers:
            - name: ray-head
              image: REGISTRY/mbtrpo:0.1.0
              envFrom:
                - secretRef:
                    name: mbtrpo-s3
              ports:
                - containerPort: 6379
                  name: gcs-server
                - containerPort: 8265
                  name: dashboard
              resources:
                requests: {cpu: "2", memory: 8Gi}
                limits: {cpu: "2", memory: 8Gi}
    workerGroupSpecs:
      - groupName: cpu
        replicas: 4
        minReplicas: 4
        maxReplicas: 4
        rayStartParams: {}
        template:
          spec:
            containers:
              - name: ray-worker
                image: REGISTRY/mbtrpo:0.1.0
                envFrom:
                  - secretRef:
                      name: mbtrpo-s3
                resources:
                  requests: {cpu: "8", memory: 16Gi}
                  limits: {cpu: "8", memory: 16Gi}
