# A Ray cluster of your own machines for the sa_gym studies (Ray's "local" provider: the
# machines exist already and are reached over ssh). Replace the addresses, the user and the
# shared folder, then, from a machine that reaches them all:
#
#   ray up docs/ray_cluster.yaml                 # installs sa_gym on every node, starts Ray
#   ray attach docs/ray_cluster.yaml             # a shell on the head node, then:
#   MUJOCO_GL=egl sa-gym reproduce --executor ray --ray-address auto --out /shared/results
#   ray down docs/ray_cluster.yaml               # stops Ray on every node
#
# Every node needs the same Python and the same package versions, and the output folder on a
# filesystem they all share (the RL seeds write their files where they run).
cluster_name: sa-gym

provider:
  type: local
  head_ip: 192.0.2.10                    # the head node (replace)
  worker_ips: [192.0.2.11, 192.0.2.12]   # the worker nodes (replace; as many as you have)

auth:
  ssh_user: researcher                   # replace
  # ssh_private_key: ~/.ssh/id_ed25519

# Ray's authentication token: create it once on this machine (`ray get-auth-token --generate`
# writes ~/.ray/auth_token); the same file goes to every node, so that the head, the workers
# and the driver agree (docs/scaling.md, "On a cluster")
file_mounts:
  "~/.ray/auth_token": "~/.ray/auth_token"

# sa_gym checked out at the same path on every node, on the shared filesystem
setup_commands:
  - cd /shared/sa_gym && python3 -m pip install "torch==2.13.0" -e ".[ray,agents]"

head_start_ray_commands:
  - ray stop
  - ray start --head --port=6379 --autoscaling-config=~/ray_bootstrap_config.yaml

worker_start_ray_commands:
  - ray stop
  - ray start --address=$RAY_HEAD_IP:6379
