# KubeRay: `kubectl apply -f docs/cluster/kuberay-rayjob.yaml`. The image must have
# soda_bench[ray] installed (e.g. FROM rayproject/ray:2.61.0-py311 + pip install). The
# results land in the head pod's /results: mount a persistent volume there (only the head,
# where the driver runs, writes it). Ray authenticates with a token (2.61 on: docs/cluster.md):
# every pod reads the same one from a Secret, made once with
#   kubectl create secret generic soda-bench-ray-token \
#     --from-literal=token="$(python -c 'import secrets; print(secrets.token_hex(32))')"
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: soda-bench-paper
spec:
  entrypoint: >-
    soda-bench reproduce --preset paper --backend ray --out /results/paper --quiet
  shutdownAfterJobFinishes: true
  rayClusterSpec:
    headGroupSpec:
      rayStartParams: {}
      template:
        spec:
          containers:
            - name: ray-head
              image: registry.example.org/soda-bench:latest
              resources: {limits: {cpu: "2", memory: 8Gi}}
              env:
                - name: RAY_AUTH_TOKEN
                  valueFrom: {secretKeyRef: {name: soda-bench-ray-token, key: token}}
              volumeMounts: [{name: results, mountPath: /results}]
          volumes:
            - name: results
              persistentVolumeClaim: {claimName: soda-bench-results}
    workerGroupSpecs:
      - groupName: cpu
        replicas: 4
        rayStartParams: {}
        template:
          spec:
            containers:
              - name: ray-worker
                image: registry.example.org/soda-bench:latest
                resources: {limits: {cpu: "16", memory: 16Gi}}
                env:
                  - name: RAY_AUTH_TOKEN
                    valueFrom: {secretKeyRef: {name: soda-bench-ray-token, key: token}}
