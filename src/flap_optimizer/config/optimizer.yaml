# Parameters of the `optimizer` node (.venv/bin/optimizer --ros-args --params-file this).
optimizer:
  ros__parameters:
    config_file: ''          # experiment spec (share/flap_optimizer/config/demo.yaml)
    out_dir: ''              # required
    resume: false            # continue out_dir with its saved spec
    instances: 0             # sim instances to start, 0 = one per CPU core
    instances_namespaces: [''] # or running instances, e.g. ['/sim0', '/sim1']
    population: 0            # 0 = the spec's value
    generations: 0
    runs: 0
    master_seed: 0
