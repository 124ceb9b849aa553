# KubeRay: `kubectl apply -f docs/cluster/kuberay-rayjob.yaml`. The image must have
# soda_bench[ray] installed (e.g. FROM rayproject/ray:2.61.0-py311 + pip install). The
# results land in the head pod's /results: mount a persistent volume there (only the head,
# where the driver runs, writes it).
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
