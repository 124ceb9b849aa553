# `ray up docs/cluster/ray-up.yaml`: a small AWS cluster for soda_bench (edit the region, the
# instance types and the worker count). Every node installs soda_bench the same way; only the
# head (where the driver runs) holds the results directory and the GNG cache.
cluster_name: soda-bench
max_workers: 4
provider:
  type: aws
  region: eu-west-1
auth:
  ssh_user: ubuntu
available_node_types:
  head:
    node_config: {InstanceType: c7i.2xlarge}
    resources: {}
  worker:
    min_workers: 4
    max_workers: 4
    node_config: {InstanceType: c7i.8xlarge}   # 32 vCPUs: 32 runs at a time
    resources: {}
head_node_type: head
setup_commands:
  # The same package on every node: the workers import soda_bench to play batches.
  - python3 -m pip install --upgrade pip
  - python3 -m pip install "soda_bench[ray] @ git+https://example.org/soda_bench.git"
  # Compile the numba kernels once per node (about 40 s), not inside the first batch.
  - python3 -c "from soda_bench.measure.bench import warm_up; warm_up()"
