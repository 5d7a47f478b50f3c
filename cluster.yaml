# Ray cluster launcher configuration for mbtrpo sweeps.
#   ray up cluster.yaml                      # start the head and the workers
#   ray dashboard cluster.yaml &             # forwards the head's 127.0.0.1:8265 over SSH
#   RAY_AUTH_MODE=token ray job submit --address http://127.0.0.1:8265 --working-dir . -- \
#       python -m mbtrpo sweep sweeps/paper.yaml --out /shared/mbtrpo-results --shared-storage
#   ray down cluster.yaml
# Security: Ray's job API runs arbitrary code. The dashboard (and with it the job API) listens on
# the head's loopback only and is reached through the SSH tunnel above; every node runs with
# token authentication (`auth_mode: token`: `ray up` creates ~/.ray/auth_token here if missing,
# ships it to the nodes and starts Ray with RAY_AUTH_MODE=token). Ray's other ports (GCS 6379,
# raylets, object managers, workers) must reach the other nodes: firewall them to the cluster's
# own network.
# Results must go to storage that every node reaches (here a shared mount, e.g. NFS at /shared):
# `mbtrpo sweep` refuses a head-local --out path when the cluster has more than one node unless
# --shared-storage says the path is such a mount.
# tests/test_deploy.py checks this file with the launcher's own schema (as `ray up` does).

cluster_name: mbtrpo
auth_mode: token

# On-premise machines reachable over SSH. Replace the placeholders.
provider:
  type: local
  head_ip: HEAD_IP            # e.g. 10.0.0.10
  worker_ips: [WORKER_IP_1, WORKER_IP_2]

auth:
  ssh_user: USER
  ssh_private_key: ~/.ssh/id_ed25519

min_workers: 2
max_workers: 2
upscaling_speed: 1.0
idle_timeout_minutes: 10

# The project is copied to every node and installed in its own virtual environment (CPU torch
# pinned by constraints.txt). Python 3.11 must be on the nodes.
file_mounts:
  ~/mbtrpo: .
rsync_exclude: [".venv", "results", "**/__pycache__"]

setup_commands:
  - cd ~/mbtrpo && (test -x .venv/bin/python || python3.11 -m venv .venv)
  - cd ~/mbtrpo && .venv/bin/pip install --quiet -c constraints.txt -e .

head_start_ray_commands:
  - ~/mbtrpo/.venv/bin/ray stop
  - ulimit -n 65536; ~/mbtrpo/.venv/bin/ray start --head --port=6379
    --dashboard-host=127.0.0.1 --autoscaling-config=~/ray_bootstrap_config.yaml

worker_start_ray_commands:
  - ~/mbtrpo/.venv/bin/ray stop
  - ulimit -n 65536; ~/mbtrpo/.venv/bin/ray start --address=$RAY_HEAD_IP:6379

# --- A cloud variant (AWS), instead of the `provider` and `auth` blocks above: -------------
# Results can go to object storage every node reaches (--out s3://BUCKET/PREFIX, credentials
# from each node's instance profile or AWS_* variables) or to a shared mount (EFS, say).
# provider:
#   type: aws
#   region: eu-central-1
# auth:
#   ssh_user: ubuntu
# available_node_types:
#   head:
#     node_config: {InstanceType: c6i.2xlarge, ImageId: ami-XXXXXXXX}
#     resources: {CPU: 8}
#   worker:
#     node_config: {InstanceType: c6i.8xlarge, ImageId: ami-XXXXXXXX}
#     resources: {CPU: 32}
#     min_workers: 0
#     max_workers: 8
# head_node_type: head
